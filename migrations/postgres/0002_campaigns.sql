-- campaigns: one submission of a base spec and the axes to vary, expanded into jobs
-- (src/job/campaign.rs); each job remembers its campaign, its place and its axis values
CREATE TABLE campaigns (
    id              TEXT PRIMARY KEY,
    qid             BIGINT GENERATED ALWAYS AS IDENTITY UNIQUE,  -- submission order
    name            TEXT NOT NULL,
    spec            TEXT NOT NULL,               -- the campaign as submitted, JSON
    axes            TEXT NOT NULL,               -- JSON list of the axis names varied, in order
    created_at      TEXT NOT NULL,
    idempotency_key TEXT UNIQUE,
    body_sha256     TEXT                         -- SHA-256 of the canonical campaign, hex
);
ALTER TABLE jobs ADD COLUMN campaign_id TEXT REFERENCES campaigns(id);
ALTER TABLE jobs ADD COLUMN campaign_index BIGINT;   -- 0-based place in the expansion
ALTER TABLE jobs ADD COLUMN campaign_axes TEXT;      -- JSON object: axis name -> value
CREATE INDEX jobs_campaign ON jobs(campaign_id, campaign_index);

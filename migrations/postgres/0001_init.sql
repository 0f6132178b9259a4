-- lienm store on PostgreSQL: the SQLite schema (migrations/sqlite/) with the queue's columns on
-- the database's clock. Never edit an applied migration; add a new file.

CREATE TABLE jobs (
    id              TEXT PRIMARY KEY,
    qid             BIGINT GENERATED ALWAYS AS IDENTITY UNIQUE,  -- submission order (SQLite's rowid)
    name            TEXT NOT NULL,
    spec            TEXT NOT NULL,               -- validated job spec, JSON
    state           TEXT NOT NULL,               -- queued running cancelling cancelled interrupted succeeded failed
    created_at      TEXT NOT NULL,
    updated_at      TEXT NOT NULL,
    points          BIGINT NOT NULL DEFAULT 0,   -- number of stored points (= next seq)
    stop_reason     TEXT,
    error           TEXT,
    attempts        BIGINT NOT NULL DEFAULT 0,
    lease_owner     TEXT,
    lease_until     TIMESTAMPTZ,                 -- by the database's now(), never a host's clock
    lease_ms        BIGINT NOT NULL DEFAULT 60000, -- the holder's lease, renewed by each point
    fence           BIGINT NOT NULL DEFAULT 0,   -- bumped at every claim; a write must present it
    idempotency_key TEXT UNIQUE,
    body_sha256     TEXT,                        -- SHA-256 of the submitted body, hex
    max_points      BIGINT,                      -- stopping limits raised by a resume
    max_energy_j    DOUBLE PRECISION
);
CREATE INDEX jobs_claimable ON jobs(qid) WHERE state IN ('queued', 'interrupted');
CREATE INDEX jobs_leased ON jobs(lease_until) WHERE state IN ('running', 'cancelling');
CREATE INDEX jobs_state ON jobs(state, qid);

CREATE TABLE points (
    job_id        TEXT NOT NULL REFERENCES jobs(id),
    seq           BIGINT NOT NULL,
    period_s      DOUBLE PRECISION NOT NULL,
    frequency_hz  DOUBLE PRECISION NOT NULL,
    energy_j      DOUBLE PRECISION NOT NULL,
    stable        BOOLEAN NOT NULL,
    fold          BOOLEAN NOT NULL,
    interaction   TEXT,                          -- e.g. "5:1 with NNM3", labelled at folds
    skipped       TEXT,                          -- the tongue a step jumped over to reach the point
    iterations    BIGINT NOT NULL,
    residual      DOUBLE PRECISION NOT NULL,
    step          DOUBLE PRECISION NOT NULL,
    probes        TEXT NOT NULL,                 -- JSON [[transverse, axial], ...] / thickness
    multipliers   BYTEA NOT NULL,                -- little-endian f64 pairs (re, im)
    checkpoint    BYTEA NOT NULL,                -- little-endian f64 state, bit exact (store/checkpoint.rs)
    PRIMARY KEY (job_id, seq)
);

CREATE TABLE events (
    id      BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    job_id  TEXT NOT NULL REFERENCES jobs(id),
    kind    TEXT NOT NULL,                       -- state | point
    seq     BIGINT,
    data    TEXT NOT NULL,                       -- JSON, as SQLite stores it
    at      TEXT NOT NULL
);
CREATE INDEX events_job ON events(job_id, id);

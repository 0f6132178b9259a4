-- lienm store: jobs, their branch points (each with the checkpoint to continue from), events.
-- Never edit an applied migration; add a new file.

CREATE TABLE jobs (
    id              TEXT PRIMARY KEY,
    name            TEXT NOT NULL,
    spec            TEXT NOT NULL,               -- validated job spec, JSON
    state           TEXT NOT NULL,               -- queued running cancelling cancelled interrupted succeeded failed
    created_at      TEXT NOT NULL,
    updated_at      TEXT NOT NULL,
    points          INTEGER NOT NULL DEFAULT 0,  -- number of stored points (= next seq)
    stop_reason     TEXT,
    error           TEXT,
    attempts        INTEGER NOT NULL DEFAULT 0,
    lease_owner     TEXT,
    lease_until_ms  INTEGER,
    fence           INTEGER NOT NULL DEFAULT 0,  -- bumped at every claim; a write must present it
    idempotency_key TEXT UNIQUE,
    body_sha256     TEXT,                        -- SHA-256 of the submitted body, hex
    max_points      INTEGER,                     -- stopping limits raised by a resume
    max_energy_j    REAL
);
CREATE INDEX jobs_state ON jobs(state, created_at);

CREATE TABLE points (
    job_id        TEXT NOT NULL REFERENCES jobs(id),
    seq           INTEGER NOT NULL,
    period_s      REAL NOT NULL,
    frequency_hz  REAL NOT NULL,
    energy_j      REAL NOT NULL,
    stable        INTEGER NOT NULL,
    fold          INTEGER NOT NULL,
    interaction   TEXT,                          -- e.g. "5:1 with NNM3", labelled at folds
    iterations    INTEGER NOT NULL,
    residual      REAL NOT NULL,
    step          REAL NOT NULL,
    probes        TEXT NOT NULL,                 -- JSON [[transverse, axial], ...] / thickness
    multipliers   BLOB NOT NULL,                 -- little-endian f64 pairs (re, im)
    checkpoint    BLOB NOT NULL,                 -- little-endian f64 state, bit exact (store/checkpoint.rs)
    PRIMARY KEY (job_id, seq)
);

CREATE TABLE events (
    id      INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id  TEXT NOT NULL REFERENCES jobs(id),
    kind    TEXT NOT NULL,                       -- state | point
    seq     INTEGER,
    data    TEXT NOT NULL,                       -- JSON
    at      TEXT NOT NULL
);
CREATE INDEX events_job ON events(job_id, id);

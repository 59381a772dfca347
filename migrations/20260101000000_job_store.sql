-- The job store: jobs, their levels of theory (with the merged statistics), the batches
-- handed to workers, and the observables of every configuration merged.
-- Timestamps are Unix milliseconds (UTC).

CREATE TABLE jobs (
    id            INTEGER PRIMARY KEY AUTOINCREMENT,
    -- The canonical JSON of the normalized spec: identical submissions share it.
    dedup_key     TEXT    NOT NULL,
    spec          TEXT    NOT NULL,
    status        TEXT    NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'canceled')),
    error         TEXT,
    created_at    INTEGER NOT NULL,
    started_at    INTEGER,
    finished_at   INTEGER
);
-- One live (or succeeded) job per spec; failed and canceled jobs may be submitted again.
CREATE UNIQUE INDEX jobs_dedup ON jobs (dedup_key) WHERE status NOT IN ('failed', 'canceled');
CREATE INDEX jobs_status ON jobs (status, id);

CREATE TABLE levels (
    job_id        INTEGER NOT NULL REFERENCES jobs (id),
    level         INTEGER NOT NULL,
    n             INTEGER NOT NULL,
    ord           INTEGER NOT NULL,
    two_body      INTEGER NOT NULL,
    configs       INTEGER NOT NULL,
    done          INTEGER NOT NULL DEFAULT 0,
    -- Merged statistics (JSON of csm_shared::service::Partial), residual, solver time.
    stats         TEXT    NOT NULL,
    residual_max  REAL,
    solve_seconds REAL    NOT NULL DEFAULT 0,
    PRIMARY KEY (job_id, level)
);

CREATE TABLE batches (
    id            INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id        INTEGER NOT NULL REFERENCES jobs (id),
    level         INTEGER NOT NULL,
    first_index   INTEGER NOT NULL,
    count         INTEGER NOT NULL,
    status        TEXT    NOT NULL CHECK (status IN ('pending', 'leased', 'done', 'failed', 'canceled')),
    -- Leases handed out, and failures plus expiries counted (3 fail the batch).
    attempts      INTEGER NOT NULL DEFAULT 0,
    failures      INTEGER NOT NULL DEFAULT 0,
    -- The current lease (kept after 'done': a repeat of the accepted post is recognized).
    token         TEXT,
    deadline      INTEGER,
    worker        TEXT,
    host          TEXT,
    last_error    TEXT,
    leased_at     INTEGER,
    finished_at   INTEGER
);
CREATE INDEX batches_pending ON batches (status, job_id, id);
CREATE INDEX batches_job ON batches (job_id, id);

CREATE TABLE config_results (
    job_id        INTEGER NOT NULL REFERENCES jobs (id),
    level         INTEGER NOT NULL,
    idx           INTEGER NOT NULL,
    batch_id      INTEGER NOT NULL REFERENCES batches (id),
    dt            REAL    NOT NULL,
    dr            REAL    NOT NULL,
    k             REAL    NOT NULL,
    eta           REAL,
    nu            REAL,
    residual      REAL    NOT NULL,
    condition_estimate REAL NOT NULL,
    seconds       REAL    NOT NULL,
    PRIMARY KEY (job_id, level, idx)
);

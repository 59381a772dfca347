-- Every lease of a batch, by whom and with which build, and how it ended: the fleet of a job
-- (who computed what, how long it took, which leases were retried and why) is read from here.
-- One row per lease; at most one row of a batch is open (outcome NULL) at a time, the lease
-- that holds it now.
CREATE TABLE batch_attempts (
    batch_id      INTEGER NOT NULL REFERENCES batches (id),
    attempt       INTEGER NOT NULL,
    job_id        INTEGER NOT NULL REFERENCES jobs (id),
    worker        TEXT    NOT NULL,
    -- The host named in the lease request, replaced by the host of the merged post.
    host          TEXT,
    -- The worker's build (JSON of BuildInfo).
    build         TEXT,
    token         TEXT    NOT NULL,
    leased_at     INTEGER NOT NULL,
    ended_at      INTEGER,
    outcome       TEXT CHECK (outcome IN ('merged', 'released', 'failed', 'expired', 'canceled')),
    error         TEXT,
    -- For a merged lease: its configurations and their solver seconds.
    configs       INTEGER,
    solve_seconds REAL,
    -- Result posts of this lease refused because it was no longer current.
    stale_posts   INTEGER NOT NULL DEFAULT 0,
    PRIMARY KEY (batch_id, attempt)
);
CREATE INDEX batch_attempts_job ON batch_attempts (job_id);

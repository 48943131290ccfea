-- schema/sql/002_jobs.sql: long-running jobs (distance matrices).
-- A job survives a restart: 'running' jobs go back to 'queued' at startup
-- and resume; pairs already computed come from the distances cache.
CREATE TABLE jobs (
    id            TEXT PRIMARY KEY,          -- 32 hex digits, random
    type          TEXT NOT NULL CHECK (type IN ('matrix')),
    params        TEXT NOT NULL,             -- JSON: {"shapes": [...], "n", "n0", "method"}
    status        TEXT NOT NULL DEFAULT 'queued'
                  CHECK (status IN ('queued', 'running', 'done', 'failed', 'canceled')),
    done          INTEGER NOT NULL DEFAULT 0, -- pairs computed
    total         INTEGER NOT NULL,           -- pairs in the job
    elapsed_s     REAL NOT NULL DEFAULT 0,    -- run time of earlier runs (before a restart)
    started       REAL,                       -- unix seconds, current run
    not_before    REAL NOT NULL DEFAULT 0,    -- retry time while shapes are still computing
    error_code    TEXT,
    error_message TEXT,
    result        TEXT,                       -- JSON {"ids", "matrix"} when done
    created       REAL NOT NULL,
    finished      REAL
);
CREATE INDEX jobs_by_status ON jobs (status, created);

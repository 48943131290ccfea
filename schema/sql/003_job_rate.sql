-- schema/sql/003_job_rate.sql: what a job's pairs cost, for its estimate.
-- A resumed job (or one over shapes whose distances are partly cached)
-- takes its first pairs from the distances cache in milliseconds; an
-- estimate from done/elapsed would promise minutes for hours of work.
-- computed: pairs this job computed itself (all runs), compute_s: their
-- seconds; GET /v1/jobs/{id} estimates the rest from them.
ALTER TABLE jobs ADD COLUMN computed INTEGER NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN compute_s REAL NOT NULL DEFAULT 0;

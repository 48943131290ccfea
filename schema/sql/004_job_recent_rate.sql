-- schema/sql/004_job_recent_rate.sql: a job's recent rate, for its estimate.
-- compute_s / computed averages over every run of the job: after a
-- restart on a faster build or a quieter machine it kept promising the
-- old pace for hours. rate_s: seconds per computed pair as an
-- exponentially weighted mean over about the last 50 computed pairs
-- (NULL until the first); GET /v1/jobs/{id} estimates the rest from it.
ALTER TABLE jobs ADD COLUMN rate_s REAL;

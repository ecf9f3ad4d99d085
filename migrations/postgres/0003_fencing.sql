-- Schema 3: fencing tokens. Each claim of a training job moves its epoch
-- on; a model write carries the epoch of the claim it was trained under
-- and is refused unless that claim is still the job's (a replica cut off
-- from the database past its lease cannot publish once another replica
-- has claimed the job).
ALTER TABLE training_jobs ADD COLUMN IF NOT EXISTS epoch bigint NOT NULL DEFAULT 0;

-- Schema 2: several replicas on one database.

-- Training jobs, claimed through the database so each runs once: a job is
-- wanted `requested` times; a claim (FOR UPDATE SKIP LOCKED) takes it for a
-- lease that the holder's process renews while it lives, and covers the
-- requests made until then (`claimed`); its release marks those `done`. A
-- job wanted beyond `done` that no live holder has is taken by any replica.
CREATE TABLE IF NOT EXISTS training_jobs (
    job         text PRIMARY KEY,
    requested   bigint NOT NULL DEFAULT 0,
    claimed     bigint NOT NULL DEFAULT 0,
    done        bigint NOT NULL DEFAULT 0,
    holder      text,
    lease_until timestamptz
);

-- Every model version ever written, once: a second writer of one version
-- fails on the key instead of replacing the first.
CREATE TABLE IF NOT EXISTS model_versions (
    mission    text NOT NULL,
    index      text NOT NULL,
    version    bigint NOT NULL,
    written_by text NOT NULL,
    written_at timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (mission, index, version)
);

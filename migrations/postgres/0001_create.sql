-- travd on PostgreSQL, schema 1: the records the sled store keeps, as
-- rows. Record columns hold the same JSON bytes as the sled trees (bytea,
-- so a record that does not decode is quarantined, not refused by the
-- database); samples lie in blocks of up to 512 per row, keyed by owner and
-- the arrival index of the block's first sample. Every statement may run
-- again on what it made (a store forced back to version 0 re-runs it).

CREATE TABLE IF NOT EXISTS domains (
    name   text PRIMARY KEY,
    record bytea NOT NULL
);

CREATE TABLE IF NOT EXISTS missions (
    id     text PRIMARY KEY,
    record bytea NOT NULL
);

-- One row per sample owner (kind 'domain' or 'mission'): its count, the
-- data version of a domain's last batch, and how many receipts it ever kept.
-- Appends lock this row, so one owner's batches are serialised across every
-- replica while different owners append in parallel.
CREATE TABLE IF NOT EXISTS sample_owners (
    kind          text NOT NULL CHECK (kind IN ('domain', 'mission')),
    owner         text NOT NULL,
    total         bigint NOT NULL DEFAULT 0,
    data_version  bigint,
    receipts_ever bigint NOT NULL DEFAULT 0,
    PRIMARY KEY (kind, owner)
);

CREATE TABLE IF NOT EXISTS sample_blocks (
    kind    text NOT NULL,
    owner   text NOT NULL,
    first   bigint NOT NULL,
    n       integer NOT NULL CHECK (n > 0),
    samples bytea NOT NULL,
    PRIMARY KEY (kind, owner, first)
);

-- A keyed batch's receipt: its digest, the total it was acknowledged with,
-- and its place among the owner's receipts (only the most recent are kept).
CREATE TABLE IF NOT EXISTS receipts (
    kind   text NOT NULL,
    owner  text NOT NULL,
    key    text NOT NULL,
    digest bytea NOT NULL,
    total  bigint NOT NULL,
    n      bigint NOT NULL,
    PRIMARY KEY (kind, owner, key)
);
CREATE INDEX IF NOT EXISTS receipts_in_order ON receipts (kind, owner, n);

CREATE TABLE IF NOT EXISTS domain_models (
    domain text NOT NULL,
    index  text NOT NULL,
    record bytea NOT NULL,
    PRIMARY KEY (domain, index)
);

CREATE TABLE IF NOT EXISTS mission_models (
    mission text NOT NULL,
    index   text NOT NULL,
    record  bytea NOT NULL,
    PRIMARY KEY (mission, index)
);

CREATE TABLE IF NOT EXISTS counters (
    name  text PRIMARY KEY,
    value bigint NOT NULL
);

CREATE SEQUENCE IF NOT EXISTS ids;

-- Schema 4: maps of the library (an elevation grid with its terrain
-- layers), one record per map.
CREATE TABLE IF NOT EXISTS maps (
    name   text PRIMARY KEY,
    record bytea NOT NULL
);

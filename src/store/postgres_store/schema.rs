//! The PostgreSQL schema: ordered SQL steps embedded from
//! `migrations/postgres/`, applied in one transaction under an advisory
//! lock, the version kept in `travd_schema`. DDL is transactional in
//! PostgreSQL, so a step that fails leaves the schema as it was.

use r2d2_postgres::postgres::Client;

use super::backend;
use crate::store::{StoreError, StoreResult};

/// The steps, in order: step `i` (0-based) takes the schema to `i + 1`.
const STEPS: [&str; 4] = [
    include_str!("../../../migrations/postgres/0001_create.sql"),
    include_str!("../../../migrations/postgres/0002_replicas.sql"),
    include_str!("../../../migrations/postgres/0003_fencing.sql"),
    include_str!("../../../migrations/postgres/0004_maps.sql"),
];

/// The advisory lock every replica's migration takes (any constant; this
/// is "travd" in ASCII).
const MIGRATION_LOCK: i64 = 0x74_7261_7664;

/// The newest schema this binary knows.
pub fn current_version() -> u32 {
    STEPS.len() as u32
}

/// Applies the missing steps; refuses a newer schema.
pub fn migrate(client: &mut Client) -> StoreResult<()> {
    let mut tx = client.transaction().map_err(backend)?;
    tx.execute("SELECT pg_advisory_xact_lock($1)", &[&MIGRATION_LOCK])
        .map_err(backend)?;
    // Created only when missing: `IF NOT EXISTS` on the existing table
    // logged a NOTICE at every start. The advisory lock above makes the
    // check and the creation one step among replicas.
    let exists: bool = tx
        .query_one("SELECT to_regclass('travd_schema') IS NOT NULL", &[])
        .map_err(backend)?
        .get(0);
    if !exists {
        tx.batch_execute("CREATE TABLE travd_schema (version integer NOT NULL)")
            .map_err(backend)?;
    }
    let found = read_version(&mut tx)?;
    let supported = current_version();
    if found > supported {
        return Err(StoreError::TooNew { found, supported });
    }
    for (i, step) in STEPS.iter().enumerate().skip(found as usize) {
        tx.batch_execute(step)
            .map_err(|e| StoreError::Backend(format!("schema step {}: {e}", i + 1)))?;
    }
    write_version(&mut tx, supported)?;
    tx.commit().map_err(backend)
}

/// The schema version (0 before the first migration).
pub fn version(client: &mut Client) -> StoreResult<u32> {
    let mut tx = client.transaction().map_err(backend)?;
    read_version(&mut tx)
}

/// Writes a raw version (tests).
pub fn force_version(client: &mut Client, version: u32) -> StoreResult<()> {
    let mut tx = client.transaction().map_err(backend)?;
    write_version(&mut tx, version)?;
    tx.commit().map_err(backend)
}

fn read_version(tx: &mut r2d2_postgres::postgres::Transaction<'_>) -> StoreResult<u32> {
    let exists: bool = tx
        .query_one("SELECT to_regclass('travd_schema') IS NOT NULL", &[])
        .map_err(backend)?
        .get(0);
    if !exists {
        return Ok(0);
    }
    let row = tx
        .query_opt("SELECT version FROM travd_schema", &[])
        .map_err(backend)?;
    Ok(row.map_or(0, |r| r.get::<_, i32>(0).max(0) as u32))
}

fn write_version(
    tx: &mut r2d2_postgres::postgres::Transaction<'_>,
    version: u32,
) -> StoreResult<()> {
    tx.batch_execute("DELETE FROM travd_schema")
        .map_err(backend)?;
    tx.execute(
        "INSERT INTO travd_schema (version) VALUES ($1)",
        &[&(version as i32)],
    )
    .map_err(backend)?;
    Ok(())
}

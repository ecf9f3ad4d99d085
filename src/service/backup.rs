//! Backing the store up while the service runs.

use super::{Service, ServiceError};

impl Service {
    /// Writes a consistent snapshot of the store to `out` while queries,
    /// ingest and training go on (writes wait while it is read); how many
    /// records it holds. A store on a database server is backed up with
    /// that database's tools ([`ServiceError::Conflict`] says which).
    pub fn backup(&self, out: &mut dyn std::io::Write) -> Result<u64, ServiceError> {
        let trees = self.store.snapshot(out)?;
        Ok(trees.iter().map(|t| t.entries).sum())
    }
}

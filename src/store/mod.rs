//! Persistence behind a small interface: source domains, missions and their
//! samples. The service knows only [`Store`]; sled is one implementation
//! ([`sled_store::SledStore`]), kept behind the trait because sled is beta
//! and a switch to another embedded store must stay a local change.

pub mod migrations;
pub mod sled_store;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::samples::{Feature, Index, Sample};

/// A source domain of the library.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DomainRecord {
    /// Domain name (a safe key).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Artificial anchor samples (method.md §1), kept apart from measurements.
    #[serde(default)]
    pub anchors: Vec<Sample>,
    /// Where the data came from, e.g. the mission it was promoted from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<String>,
}

/// Per-index settings of a mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IndexSettings {
    /// lam_th.
    #[serde(default = "default_threshold")]
    pub lambda_threshold: f64,
}

fn default_threshold() -> f64 {
    0.8
}

impl Default for IndexSettings {
    fn default() -> Self {
        Self {
            lambda_threshold: default_threshold(),
        }
    }
}

/// A mission: a target domain being driven, with its chosen sources.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionRecord {
    /// Identifier.
    pub id: String,
    /// Human name.
    pub name: String,
    /// Source domains.
    pub sources: Vec<String>,
    /// Modelled indices and their settings.
    pub indices: std::collections::BTreeMap<Index, IndexSettings>,
    /// Model inputs.
    pub features: Vec<Feature>,
    /// Seed of every search.
    pub seed: u64,
}

/// Why the store failed.
#[derive(Debug, Error)]
pub enum StoreError {
    /// The underlying database failed.
    #[error("store: {0}")]
    Backend(String),
    /// The store was written by a newer travd.
    #[error(
        "the store has schema version {found}, newer than this binary's {supported}: upgrade travd"
    )]
    TooNew {
        /// Version on disk.
        found: u32,
        /// Newest version this binary knows.
        supported: u32,
    },
    /// Another process holds the store.
    #[error("the store at {0} is in use by another process (could not acquire its lock)")]
    Locked(String),
    /// A record on disk does not decode.
    #[error("corrupt record in {tree}: {reason}")]
    Corrupt {
        /// Tree.
        tree: &'static str,
        /// Decoding error.
        reason: String,
    },
}

/// Result of store operations.
pub type StoreResult<T> = Result<T, StoreError>;

/// What the service needs from persistence. Writes are atomic per call;
/// [`Store::flush`] makes everything written so far durable.
pub trait Store: Send + Sync {
    /// Creates or replaces a domain record.
    fn put_domain(&self, domain: &DomainRecord) -> StoreResult<()>;
    /// A domain record.
    fn domain(&self, name: &str) -> StoreResult<Option<DomainRecord>>;
    /// Every domain record, by name.
    fn domains(&self) -> StoreResult<Vec<DomainRecord>>;
    /// Deletes a domain and its samples; false if it did not exist.
    fn delete_domain(&self, name: &str) -> StoreResult<bool>;
    /// Appends samples to a domain, all or nothing; returns the new total.
    fn append_domain_samples(&self, name: &str, samples: &[Sample]) -> StoreResult<usize>;
    /// A domain's samples in arrival order.
    fn domain_samples(&self, name: &str) -> StoreResult<Vec<Sample>>;
    /// Creates or replaces a mission record.
    fn put_mission(&self, mission: &MissionRecord) -> StoreResult<()>;
    /// A mission record.
    fn mission(&self, id: &str) -> StoreResult<Option<MissionRecord>>;
    /// Every mission record.
    fn missions(&self) -> StoreResult<Vec<MissionRecord>>;
    /// Appends samples to a mission, all or nothing; returns the new total.
    fn append_mission_samples(&self, id: &str, samples: &[Sample]) -> StoreResult<usize>;
    /// A mission's samples in arrival order.
    fn mission_samples(&self, id: &str) -> StoreResult<Vec<Sample>>;
    /// A fresh unique id (monotonic).
    fn next_id(&self) -> StoreResult<u64>;
    /// Makes every write so far durable; call before acknowledging data.
    fn flush(&self) -> StoreResult<()>;
}

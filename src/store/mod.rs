//! Persistence behind a small interface: source domains, missions and their
//! samples. The service knows only [`Store`]: sled is the embedded default
//! ([`sled_store::SledStore`], one process), PostgreSQL the store several
//! replicas share ([`postgres_store::PostgresStore`]); both pass one
//! conformance suite (`conformance`).

pub mod backup;
pub mod blocks;
mod codec;
#[cfg(test)]
pub(crate) mod conformance;
pub mod group_commit;
mod keys;
pub mod location;
mod map_records;
pub mod migrations;
mod model_records;
pub mod postgres_store;
pub mod quarantine;
mod records;
pub mod sled_store;

use thiserror::Error;

use crate::domain::terrain_map::TerrainMap;
use crate::domain::{Mission, MissionModel, Receipt, ReferenceFit, SourceDomain};
use crate::samples::{Index, Sample};

/// A stored record that did not decode at start or since: not served,
/// reported instead.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Quarantined {
    /// Tree (record kind).
    pub tree: &'static str,
    /// Key (a domain name, a mission id, `owner\0index`).
    pub key: String,
    /// Why it does not decode.
    pub reason: String,
}

/// Why the store failed.
#[derive(Debug, Error)]
pub enum StoreError {
    /// The underlying database failed.
    #[error("store: {0}")]
    Backend(String),
    /// The database cannot be reached now (down, restarting, cut off, or
    /// slower than the store timeout): nothing was written; retry.
    #[error("the store cannot be reached: {0}")]
    Unavailable(String),
    /// The store's disk is full: nothing was written; retry once space is
    /// freed.
    #[error("the store's disk is full: {0}")]
    Full(String),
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
    /// A batch key already names a different batch of this owner.
    #[error("batch key {0:?} was already used for a different batch")]
    KeyReused(String),
    /// Another process holds the store.
    #[error("the store at {0} is in use by another process (could not acquire its lock)")]
    Locked(String),
    /// A value would be written as a record that does not read back: the
    /// write is refused, nothing is stored.
    #[error("refused to write {tree} record {key:?}: it would not read back ({reason})")]
    Unwritable {
        /// Tree.
        tree: &'static str,
        /// Key.
        key: String,
        /// Why.
        reason: String,
    },
    /// Another replica already wrote this version of a mission model:
    /// versions are written once.
    #[error("version {version} of mission {mission}'s {index} model was already written")]
    VersionTaken {
        /// Mission id.
        mission: String,
        /// Index name.
        index: &'static str,
        /// The version.
        version: u64,
    },
    /// A model write under a claim on a training job that another process
    /// has claimed since (this one's lease ran out, while it was cut off
    /// from the database, say): nothing was written.
    #[error(
        "claim {epoch} on training job {job} was taken over by another replica: its write is refused"
    )]
    Fenced {
        /// The job.
        job: String,
        /// The stale claim's epoch.
        epoch: u64,
    },
    /// A write names a mission that does not exist (never created, or
    /// deleted): nothing was written.
    #[error("mission {0:?} does not exist")]
    NoMission(String),
    /// This store does not do what was asked (a snapshot of a database
    /// server, say); the message says what to use instead.
    #[error("{0}")]
    Unsupported(String),
    /// A record on disk does not decode.
    #[error("corrupt record in {tree}: {reason}")]
    Corrupt {
        /// Tree.
        tree: &'static str,
        /// Decoding error.
        reason: String,
    },
}

/// What an append did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Appended {
    /// The owner's total after the batch (for a replay: as it was then).
    pub total: usize,
    /// The batch's receipt was already stored: nothing was written.
    pub replayed: bool,
}

/// A process's claim on a training job, and its fencing token: a model
/// written under it ([`Store::put_mission_model`]) is refused with
/// [`StoreError::Fenced`] once another process has claimed the job since.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobClaim {
    /// The job.
    pub job: String,
    /// How many claims the job has had, this one included (0 on a store
    /// of one process, where nothing else claims).
    pub epoch: u64,
}

/// Result of store operations.
pub type StoreResult<T> = Result<T, StoreError>;

/// A change another replica made to a shared store, for this one's live
/// views and served models.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StoreEvent {
    /// Samples were appended to a mission; `total` is its count now.
    Samples {
        /// Mission id.
        mission: String,
        /// The mission's samples after the batch.
        total: usize,
    },
    /// A version of a mission model was written.
    Model {
        /// Mission id.
        mission: String,
        /// Its index.
        index: Index,
    },
    /// A mission's record was replaced or deleted: what was read of it
    /// may be stale.
    Mission {
        /// Mission id.
        mission: String,
    },
    /// Events may have been missed (the listener reconnected): whatever
    /// was loaded from the store may be behind it.
    Resync,
}

/// Where a shared store delivers [`StoreEvent`]s (on a thread of its own,
/// which may block).
pub type EventSink = std::sync::Arc<dyn Fn(StoreEvent) + Send + Sync>;

/// What the service needs from persistence. Writes are atomic per call;
/// [`Store::flush`] makes everything written so far durable.
pub trait Store: Send + Sync {
    /// Creates or replaces a domain record.
    fn put_domain(&self, domain: &SourceDomain) -> StoreResult<()>;
    /// A domain record.
    fn domain(&self, name: &str) -> StoreResult<Option<SourceDomain>>;
    /// Every domain record, by name.
    fn domains(&self) -> StoreResult<Vec<SourceDomain>>;
    /// Deletes a domain, its samples and its reference GPRs; false if it
    /// did not exist.
    fn delete_domain(&self, name: &str) -> StoreResult<bool>;
    /// Appends samples to a domain and sets its data version, in one
    /// all-or-nothing step (creating a bare record if there is none) that
    /// also keeps `receipt` (and forgets the one that falls out of the
    /// owner's most recent [`crate::domain::RECEIPTS_KEPT`]); a batch whose
    /// receipt is kept is not stored again ([`StoreError::KeyReused`] if its
    /// digest differs).
    fn append_domain_samples(
        &self,
        name: &str,
        samples: &[Sample],
        data_version: u64,
        receipt: Option<&Receipt>,
    ) -> StoreResult<Appended>;
    /// A domain's samples in arrival order.
    fn domain_samples(&self, name: &str) -> StoreResult<Vec<Sample>>;
    /// A domain's samples from position `start` (0-based, arrival order) on.
    fn domain_samples_from(&self, name: &str, start: usize) -> StoreResult<Vec<Sample>>;
    /// How many samples a domain has (a kept count: O(1)).
    fn domain_sample_count(&self, name: &str) -> StoreResult<usize>;
    /// Creates or replaces a map.
    fn put_map(&self, map: &TerrainMap) -> StoreResult<()>;
    /// A map.
    fn map(&self, name: &str) -> StoreResult<Option<TerrainMap>>;
    /// The names of every map, in order (a map can be megabytes: read
    /// one at a time).
    fn map_names(&self) -> StoreResult<Vec<String>>;
    /// Deletes a map; false if there was none.
    fn delete_map(&self, name: &str) -> StoreResult<bool>;
    /// Creates or replaces a mission record.
    fn put_mission(&self, mission: &Mission) -> StoreResult<()>;
    /// A mission record.
    fn mission(&self, id: &str) -> StoreResult<Option<Mission>>;
    /// Every mission record.
    fn missions(&self) -> StoreResult<Vec<Mission>>;
    /// Replaces the record of a mission that exists
    /// ([`StoreError::NoMission`] if it does not: a deleted mission is not
    /// brought back).
    fn update_mission(&self, mission: &Mission) -> StoreResult<()>;
    /// Deletes a mission and everything it owns (its record, samples and
    /// their count, receipts, models, the versions written and its
    /// training jobs) in one all-or-nothing step; false if it did not
    /// exist. From then on appends and model writes for it are refused
    /// with [`StoreError::NoMission`].
    fn delete_mission(&self, id: &str) -> StoreResult<bool>;
    /// Appends samples to an existing mission ([`StoreError::NoMission`]
    /// otherwise), all or nothing, with `receipt` as for
    /// [`Store::append_domain_samples`].
    fn append_mission_samples(
        &self,
        id: &str,
        samples: &[Sample],
        receipt: Option<&Receipt>,
    ) -> StoreResult<Appended>;
    /// A mission's samples in arrival order.
    fn mission_samples(&self, id: &str) -> StoreResult<Vec<Sample>>;
    /// How many samples a mission has (a kept count: O(1)).
    fn mission_sample_count(&self, id: &str) -> StoreResult<usize>;
    /// A mission's `n` most recent samples, in arrival order; reads only
    /// those, whatever the mission holds.
    fn recent_mission_samples(&self, id: &str, n: usize) -> StoreResult<Vec<Sample>>;
    /// Up to `limit` of a mission's samples after `cursor` (from the start
    /// when `None`), in arrival order, each with the cursor that follows it.
    fn mission_samples_page(
        &self,
        id: &str,
        cursor: Option<u64>,
        limit: usize,
    ) -> StoreResult<Vec<(u64, Sample)>>;
    /// Creates or replaces the persisted reference GPR of a domain's index.
    fn put_reference(&self, reference: &ReferenceFit) -> StoreResult<()>;
    /// The persisted reference GPR of a domain's index.
    fn reference(&self, domain: &str, index: Index) -> StoreResult<Option<ReferenceFit>>;
    /// Creates or replaces the persisted current model of an existing
    /// mission's index ([`StoreError::NoMission`] otherwise), trained under
    /// `claim` when a training job made it ([`StoreError::Fenced`] if the
    /// job was claimed by another process since).
    fn put_mission_model(&self, model: &MissionModel, claim: Option<&JobClaim>) -> StoreResult<()>;
    /// Every persisted mission model.
    fn mission_models(&self) -> StoreResult<Vec<MissionModel>>;
    /// The persisted current model of a mission's index.
    fn mission_model(&self, mission: &str, index: Index) -> StoreResult<Option<MissionModel>>;
    /// A fresh unique id (monotonic).
    fn next_id(&self) -> StoreResult<u64>;
    /// The next mission's number: 1 in a fresh store, then one more each
    /// call, safe against concurrent callers.
    fn next_mission_number(&self) -> StoreResult<u64>;
    /// Bytes the store takes on disk.
    fn size_on_disk(&self) -> StoreResult<u64>;
    /// Records that did not decode (skipped by every listing).
    fn quarantined(&self) -> Vec<Quarantined>;
    /// Makes every write so far durable; call before acknowledging data.
    fn flush(&self) -> StoreResult<()>;

    // Several processes on one store. The embedded store has one process:
    // nothing else claims a job or writes behind its back, so these keep
    // their single-process defaults there.

    /// Whether other processes may write to this store.
    fn shared(&self) -> bool {
        false
    }
    /// Whether the store answers now (a database server may be down; an
    /// embedded store is always there once open).
    fn reachable(&self) -> StoreResult<()> {
        Ok(())
    }
    /// Records that training job `job` is wanted (once more).
    fn request_job(&self, _job: &str) -> StoreResult<()> {
        Ok(())
    }
    /// Claims `job` for this process for a lease kept alive while the
    /// process lives; `None` if a live process holds it or nothing was
    /// asked of it since its last run.
    fn claim_job(&self, job: &str) -> StoreResult<Option<JobClaim>> {
        Ok(Some(JobClaim {
            job: job.to_string(),
            epoch: 0,
        }))
    }
    /// Releases a claimed job: the requests made before its claim are done.
    fn release_job(&self, _job: &str) -> StoreResult<()> {
        Ok(())
    }
    /// Jobs wanted that no live process holds: a released job asked for
    /// again, or the job of a process whose lease ran out.
    fn orphaned_jobs(&self) -> StoreResult<Vec<String>> {
        Ok(Vec::new())
    }
    /// The newest version of (mission, index) written, without reading
    /// the model: what a process compares with the version it serves
    /// before it loads another's.
    fn newest_model_version(&self, mission: &str, index: Index) -> StoreResult<Option<u64>> {
        Ok(self.mission_model(mission, index)?.map(|m| m.version))
    }
    /// Delivers what other processes change to `sink` from now on.
    fn listen(&self, _sink: EventSink) -> StoreResult<()> {
        Ok(())
    }

    /// Writes a consistent snapshot of the whole store to `out` while it
    /// serves ([`backup`]); what it holds per tree. A database server
    /// has its own tools ([`StoreError::Unsupported`] here).
    fn snapshot(&self, _out: &mut dyn std::io::Write) -> StoreResult<Vec<backup::TreeCount>> {
        Err(StoreError::Unsupported(
            "this store is backed up with its database's own tools (PostgreSQL: pg_dump of travd's tables; see docs/operations.md)".into(),
        ))
    }
}

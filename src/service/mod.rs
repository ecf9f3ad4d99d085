//! The use cases both transports share: the source library, missions, ingest,
//! background retraining and queries. Knows the store only as [`Store`].

mod backup;
pub mod error;
pub mod events;
pub mod layer_images;
pub mod layer_views;
mod library;
pub mod map_layers;
pub mod maps;
mod mission_changes;
mod missions;
pub mod model_views;
pub mod models;
mod move_outlook;
pub mod plan_views;
mod planning;
pub mod prediction_views;
mod queries;
pub mod references;
mod replicas;
mod restore;
pub mod route_views;
mod routes;
mod running;
mod sample_export;
mod sampling;
pub mod sampling_views;
pub mod store_health;
pub mod telemetry;
pub mod trainer;
pub mod training;
pub mod training_pool;
pub mod views;

use std::sync::Arc;

use crate::samples::Index;
use crate::store::Store;
use travd_engine::hyper::options::SparseOptions;

pub use error::ServiceError;
pub use missions::{DEFAULT_SAMPLE_PAGE, MAX_SAMPLE_PAGE};
pub use models::ModelStatus;
pub use queries::{CurveInputs, MAX_QUERY_POINTS, PredictQuery};
pub use route_views::{RouteAnswer, RouteComparison};
pub use sample_export::SamplesCsv;
pub use telemetry::{TelemetryHeader, TelemetryReport, TelemetrySession};
pub use views::{
    Curve, DomainSummary, ModelView, PointRisk, Prediction, Promotion, QuarantinedRecord,
    ReferenceCurve, ReferenceModelView, ReferencePoint, ReferenceView, RiskAnswer, SamplePage,
};

use models::ModelRegistry;
use references::ReferenceCache;

/// Seconds since the Unix epoch, for the record of when models were made.
pub fn now_unix() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// What an ingest did: the client's acknowledgement (REST answers it as is).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
pub struct Ingested {
    /// Samples in the batch.
    pub accepted: usize,
    /// The owner's total after it (for a replay: as first acknowledged).
    pub total: usize,
    /// A retry of a batch already stored under its key: nothing was written.
    pub replayed: bool,
}

impl Ingested {
    fn of(batch: &crate::domain::Batch, appended: crate::store::Appended) -> Self {
        Self {
            accepted: batch.len(),
            total: appended.total,
            replayed: appended.replayed,
        }
    }
}

/// The application core.
pub struct Service {
    store: Arc<dyn Store>,
    models: ModelRegistry,
    references: ReferenceCache,
    sample_events: events::SampleEvents,
    trainer: trainer::TrainerHandle,
    settings: ServiceSettings,
    /// Held for writing by every change to the library's membership (a
    /// domain put, appended, deleted or promoted; a mission created on
    /// sources), for reading by a fit's write-back: each such change is
    /// atomic with respect to the others, whatever the store's writes.
    library: std::sync::RwLock<()>,
    /// Mission records by id, kept so a query does not wait on the store:
    /// replaced by this process's changes, dropped when another replica
    /// changes or deletes the mission (its store event) and after a resync.
    missions: std::sync::RwLock<std::collections::HashMap<String, crate::domain::Mission>>,
    /// The retrains running now, stopped when their mission is deleted.
    running: running::RunningTrainings,
    /// Whether the store answers, as last seen.
    store_health: store_health::StoreHealth,
    /// Map layers computed lately, by map, model versions and settings.
    layers: map_layers::LayerCache,
}

/// How large sources and missions are handled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServiceSettings {
    /// When a reference GPR is fitted sparse, and with how many inducing
    /// inputs (method.md §9).
    pub sparse: SparseOptions,
    /// Most recent target samples a mission model is conditioned on.
    pub max_target_samples: usize,
}

impl Default for ServiceSettings {
    fn default() -> Self {
        Self {
            sparse: SparseOptions::default(),
            max_target_samples: training::MAX_TARGET_SAMPLES,
        }
    }
}

impl Service {
    /// A service over `store` with the default settings; `trainer` receives
    /// the background jobs.
    pub fn new(store: Arc<dyn Store>, trainer: trainer::TrainerHandle) -> Self {
        Self::with_settings(store, trainer, ServiceSettings::default())
    }

    /// A service with explicit settings.
    pub fn with_settings(
        store: Arc<dyn Store>,
        trainer: trainer::TrainerHandle,
        settings: ServiceSettings,
    ) -> Self {
        Self {
            store,
            models: ModelRegistry::default(),
            references: ReferenceCache::default(),
            sample_events: events::SampleEvents::default(),
            trainer,
            settings,
            library: std::sync::RwLock::new(()),
            missions: Default::default(),
            running: Default::default(),
            store_health: Default::default(),
            layers: Default::default(),
        }
    }

    /// Whether the store answers, as last seen (probed in the background).
    pub fn store_health(&self) -> &store_health::StoreHealth {
        &self.store_health
    }

    /// The library for a change (see [`Service::library`]'s field).
    fn library_change(&self) -> std::sync::RwLockWriteGuard<'_, ()> {
        self.library
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The library held still while a fit is written back.
    fn library_still(&self) -> std::sync::RwLockReadGuard<'_, ()> {
        self.library
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The store (for shutdown).
    pub fn store(&self) -> &Arc<dyn Store> {
        &self.store
    }

    /// Stored records that did not decode: not served, reported.
    pub fn quarantined(&self) -> Vec<views::QuarantinedRecord> {
        self.store
            .quarantined()
            .into_iter()
            .map(|q| views::QuarantinedRecord {
                kind: q.tree,
                key: q.key.replace('\0', "/"),
                reason: q.reason,
            })
            .collect()
    }

    /// Changes of any mission model, for watchers.
    pub fn subscribe_models(&self) -> tokio::sync::broadcast::Receiver<(String, Index)> {
        self.models.subscribe()
    }

    /// `id`'s changes from now on, with the mission as it is now: the
    /// channels are subscribed before the mission is read, so nothing
    /// between is missed.
    pub fn watch_mission(
        &self,
        id: &crate::domain::MissionId,
    ) -> Result<events::MissionWatch, ServiceError> {
        let models = self.subscribe_models();
        let samples = self.subscribe_samples();
        Ok(events::MissionWatch::new(
            self.mission(id)?,
            models,
            samples,
        ))
    }

    /// Samples stored in any mission, for live views.
    pub fn subscribe_samples(&self) -> tokio::sync::broadcast::Receiver<events::LiveChange> {
        self.sample_events.subscribe()
    }
}

//! The service among several replicas on one shared store: jobs asked for
//! through the store (so any replica may run them, and one does), models
//! and samples written by another replica taken in as they arrive, and
//! jobs orphaned by a lost replica picked up.

use std::sync::{Arc, Weak};

use crate::domain::MissionModel;
use crate::samples::Index;
use crate::store::StoreEvent;

use super::models::{ModelState, ModelStatus};
use super::trainer::Job;
use super::{Service, ServiceError};

impl Service {
    /// Asks for `job`: recorded in the store (where another replica may
    /// take it) and queued here.
    pub(super) fn submit(&self, job: Job) {
        if let Err(e) = self.store.request_job(&job.key()) {
            tracing::warn!(?job, error = %e, "could not record the job in the store; running it here");
        }
        self.trainer.submit(job);
    }

    /// Queues the jobs the store holds that no live replica does (a lost
    /// replica's, or one asked for while another replica ran it); returns
    /// how many.
    pub fn adopt_orphaned_jobs(&self) -> Result<usize, ServiceError> {
        let mut adopted = 0;
        for key in self.store.orphaned_jobs()? {
            match Job::from_key(&key) {
                Some(job) => {
                    tracing::info!(?job, "taking up a job no live replica holds");
                    self.trainer.submit(job);
                    adopted += 1;
                }
                None => tracing::warn!(key, "a stored job this binary does not know"),
            }
        }
        Ok(adopted)
    }

    /// Takes in what other replicas write from now on: their models are
    /// served here, their samples shown to this replica's live views.
    pub fn follow_store(self: &Arc<Self>) -> Result<(), ServiceError> {
        let service: Weak<Service> = Arc::downgrade(self);
        self.store.listen(Arc::new(move |event| {
            if let Some(service) = service.upgrade() {
                service.on_store_event(event);
            }
        }))?;
        Ok(())
    }

    fn on_store_event(&self, event: StoreEvent) {
        let result = match event {
            StoreEvent::Samples { mission, total } => {
                self.sample_events.stored(&mission, total);
                Ok(())
            }
            StoreEvent::Model { mission, index } => self.refresh_model(&mission, index),
            StoreEvent::Mission { mission } => self.reread_mission(&mission),
            StoreEvent::Resync => self.resync(),
        };
        if let Err(e) = result {
            tracing::warn!(error = %e, "could not take in another replica's change");
        }
    }

    /// Takes in another replica's change to a mission: the record as it
    /// now is replaces the kept one, and a deleted mission is forgotten
    /// here too.
    fn reread_mission(&self, id: &str) -> Result<(), ServiceError> {
        match self.store.mission(id)? {
            Some(mission) => self.keep_mission(&mission),
            None => self.forget_mission(id),
        }
        Ok(())
    }

    /// Catches up after events may have been missed: every kept mission
    /// record is read again (a deleted one forgotten), every newer model
    /// served, then every live view told to read its mission again (it may
    /// have missed a batch stored meanwhile), even when catching up failed.
    fn resync(&self) -> Result<(), ServiceError> {
        let caught_up = self.catch_up();
        self.sample_events.resync();
        caught_up
    }

    fn catch_up(&self) -> Result<(), ServiceError> {
        let kept: Vec<String> = self
            .missions
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .keys()
            .cloned()
            .collect();
        for id in kept {
            self.reread_mission(&id)?;
        }
        for model in self.store.mission_models()? {
            self.adopt_model(model);
        }
        Ok(())
    }

    /// Serves the stored model of (mission, index) if it is newer than
    /// the one served; its version is asked for first, so a model is read
    /// and rebuilt only when there is a newer one.
    pub(super) fn refresh_model(&self, mission: &str, index: Index) -> Result<(), ServiceError> {
        let served = self.models.get(mission, index).version;
        let newer = self
            .store
            .newest_model_version(mission, index)?
            .is_some_and(|v| v > served);
        if newer && let Some(model) = self.store.mission_model(mission, index)? {
            self.adopt_model(model);
        }
        Ok(())
    }

    /// Serves `record` if it is newer than what is served (watchers are
    /// told).
    pub(super) fn adopt_model(&self, record: MissionModel) {
        let current = self.models.get(record.mission.as_str(), record.index);
        if record.version <= current.version {
            return;
        }
        let (mission, index) = (record.mission.to_string(), record.index);
        if let Some(state) = state_of(record) {
            tracing::info!(
                mission,
                index = index.name(),
                version = state.version,
                "model version from the store served"
            );
            self.models.set(&mission, index, state);
        }
    }
}

/// The served state of a persisted model; `None` (logged) if it does not
/// rebuild.
pub(super) fn state_of(record: MissionModel) -> Option<ModelState> {
    let model = match record.export.to_model() {
        Ok(m) => m,
        Err(e) => {
            tracing::warn!(mission = %record.mission, index = record.index.name(), error = %e, "a persisted model does not rebuild; it will be retrained");
            return None;
        }
    };
    Some(ModelState {
        version: record.version,
        status: ModelStatus::Ready,
        trained_on: record.trained_on,
        error: None,
        model: Some(Arc::new(model)),
        export: Some(Arc::new(record.export)),
        trained_at: record.history.last().map(|h| h.trained_at),
        source_versions: record.source_versions,
        history: record.history,
    })
}

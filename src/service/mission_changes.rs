//! Correcting a mission: changing its name, sources or index settings, and
//! deleting it with everything it owns. Either is atomic in the store; the
//! other replicas hear of it through the store's events.

use crate::domain::{FieldError, Mission, MissionId, MissionPatch};

use super::Service;
use super::error::ServiceError;

impl Service {
    /// Applies `patch` to a mission and returns it as it now is. A change of
    /// sources or settings retrains its models; each new version records
    /// the method and lam_th it was learned with.
    #[tracing::instrument(skip_all, fields(mission = id.as_str()))]
    pub fn update_mission(
        &self,
        id: &MissionId,
        patch: MissionPatch,
    ) -> Result<Mission, ServiceError> {
        let _change = self.library_change();
        let mut mission = self
            .store
            .mission(id.as_str())?
            .ok_or_else(|| ServiceError::NotFound(format!("mission {:?}", id.as_str())))?;
        for (index, change) in &patch.indices {
            let Some(settings) = mission.indices.get_mut(index) else {
                // The request is well formed; this mission does not model it.
                return Err(ServiceError::FieldConflict(FieldError::new(
                    format!("indices.{}", index.name()),
                    format!("mission {id} does not model {}", index.name()),
                )));
            };
            *settings = change.applied_to(*settings);
        }
        let retrains = patch.retrains();
        if let Some(choice) = patch.sources {
            let (sources, default_sources) =
                self.choose_sources(choice, &mission.features, &mission.indices)?;
            mission.sources = sources;
            mission.default_sources = default_sources;
        }
        if let Some(name) = patch.name {
            mission.name = name;
        }
        self.store.update_mission(&mission)?;
        self.store.flush()?;
        self.keep_mission(&mission);
        if retrains {
            self.schedule_mission(&mission);
        }
        Ok(mission)
    }

    /// Deletes a mission with its samples, models, receipts and jobs, at
    /// once; a retrain running for it publishes nothing. A domain only
    /// deleted missions used can be deleted afterwards.
    #[tracing::instrument(skip_all, fields(mission = id.as_str()))]
    pub fn delete_mission(&self, id: &MissionId) -> Result<(), ServiceError> {
        let _change = self.library_change();
        if !self.store.delete_mission(id.as_str())? {
            return Err(ServiceError::NotFound(format!("mission {:?}", id.as_str())));
        }
        self.store.flush()?;
        self.forget_mission(id.as_str());
        tracing::info!("mission deleted");
        Ok(())
    }

    /// Keeps a copy of a mission's record for the queries that follow.
    pub(super) fn keep_mission(&self, mission: &Mission) {
        self.missions
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .insert(mission.id.to_string(), mission.clone());
    }

    /// Forgets a deleted mission: its record, its models, and its live
    /// views, which are told it is gone.
    pub(super) fn forget_mission(&self, id: &str) {
        self.missions
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .remove(id);
        self.models.forget(id);
        let stopped = self.running.cancel_mission(id);
        if stopped > 0 {
            tracing::info!(
                mission = id,
                retrains = stopped,
                "stopping the deleted mission's retrains"
            );
        }
        self.sample_events.deleted(id);
    }
}

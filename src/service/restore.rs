//! A start: the persisted mission models served again, and what is behind
//! its samples, sources or settings queued for retraining.

use std::collections::BTreeMap;

use crate::domain::Mission;
use crate::samples::Index;

use super::Service;
use super::error::ServiceError;
use super::trainer::Job;

impl Service {
    /// Loads the persisted mission models and queues what is stale: a
    /// model trained on fewer samples or older sources than the store now
    /// holds, a model never trained, a reference GPR never fitted.
    pub fn restore(&self) -> Result<(), ServiceError> {
        let restored = self.load_persisted_models()?;
        let mut domains: BTreeMap<String, u64> = BTreeMap::new();
        for domain in self.store.domains()? {
            let mut fitted = true;
            for index in Index::ALL {
                let stored = self.stored_reference(domain.name.as_str(), index)?;
                fitted &= stored.is_some_and(|r| r.data_version == domain.data_version);
            }
            domains.insert(domain.name.to_string(), domain.data_version);
            if !fitted {
                self.submit(Job::Reference(domain.name));
            }
        }
        let mut stale = 0;
        for mission in self.store.missions()? {
            stale += self.queue_if_stale(&mission, &domains)?;
        }
        let quarantined = self.store.quarantined().len();
        tracing::info!(restored, stale, quarantined, "persisted models loaded");
        Ok(())
    }

    /// Serves every persisted model that rebuilds; returns how many.
    fn load_persisted_models(&self) -> Result<usize, ServiceError> {
        let mut restored = 0;
        for record in self.store.mission_models()? {
            let (mission, index) = (record.mission.to_string(), record.index);
            if let Some(state) = super::replicas::state_of(record) {
                self.models.set(&mission, index, state);
                restored += 1;
            }
        }
        Ok(restored)
    }

    /// Queues a retrain of each of the mission's models that is behind its
    /// samples or sources; returns how many.
    fn queue_if_stale(
        &self,
        mission: &Mission,
        domains: &BTreeMap<String, u64>,
    ) -> Result<usize, ServiceError> {
        let id = mission.id.as_str();
        let have = self.store.mission_sample_count(id)?;
        let sources: BTreeMap<String, u64> = mission
            .sources
            .iter()
            .filter_map(|s| domains.get(s.as_str()).map(|v| (s.to_string(), *v)))
            .collect();
        let mut queued = 0;
        for (&index, settings) in &mission.indices {
            let state = self.models.get(id, index);
            let current = state.model.is_some()
                && state.trained_on == have
                && state.trained_with(settings)
                && state.source_versions == sources;
            if !current && (have > 0 || state.model.is_some()) {
                self.models.mark_training(id, index);
                self.submit(Job::Mission(mission.id.clone(), index));
                queued += 1;
            }
        }
        Ok(queued)
    }
}

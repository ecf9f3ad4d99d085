//! Missions: creation, in-situ samples, and their models, retrained in the
//! background per (mission, index) and persisted so a restart answers with
//! the same versions.

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::engine::gpr::GpModel;
use crate::samples::{Feature, Index, Sample};
use crate::store::{IndexSettings, MissionModelRecord, MissionRecord};

use super::Service;
use super::batch::{Owner, normalise_batch};
use super::error::ServiceError;
use super::models::{ModelState, ModelStatus};
use super::names::check_name;
use super::trainer::Job;
use super::training::{TargetSamples, train};
use super::views::{ModelView, NewMission, SamplePage};

/// Samples a page holds when no limit is asked for.
pub const DEFAULT_SAMPLE_PAGE: usize = 1_000;
/// Most samples one page may hold.
pub const MAX_SAMPLE_PAGE: usize = 10_000;

impl Service {
    /// Creates a mission and returns it.
    pub fn create_mission(&self, request: NewMission) -> Result<MissionRecord, ServiceError> {
        if request.name.trim().is_empty() {
            return Err(ServiceError::Invalid("mission name is empty".into()));
        }
        let all: Vec<String> = self.store.domains()?.into_iter().map(|d| d.name).collect();
        let sources = request.sources.unwrap_or_else(|| all.clone());
        if sources.is_empty() {
            return Err(ServiceError::Invalid(
                "a mission needs at least one source domain".into(),
            ));
        }
        if let Some(missing) = sources.iter().find(|s| !all.contains(s)) {
            return Err(ServiceError::Invalid(format!(
                "source domain {missing:?} does not exist"
            )));
        }
        let features = request.features.unwrap_or_else(|| vec![Feature::PitchDeg]);
        if features != [Feature::PitchDeg] {
            return Err(ServiceError::Invalid(
                "only features [\"pitch_deg\"] are supported so far".into(),
            ));
        }
        let indices = request.indices.unwrap_or_else(|| {
            [
                (Index::Slip, IndexSettings::default()),
                (Index::Power, IndexSettings::default()),
            ]
            .into_iter()
            .collect()
        });
        if indices.is_empty() {
            return Err(ServiceError::Invalid(
                "a mission needs at least one index".into(),
            ));
        }
        for (i, s) in &indices {
            if s.lambda_threshold.is_nan() || s.lambda_threshold > 1.0 {
                return Err(ServiceError::Invalid(format!(
                    "{} lambda_threshold {} must be at most 1",
                    i.name(),
                    s.lambda_threshold
                )));
            }
        }
        let id = format!("m{}", self.store.next_id()?);
        let mission = MissionRecord {
            id,
            name: request.name,
            sources,
            indices,
            features,
            seed: request.seed,
        };
        self.store.put_mission(&mission)?;
        self.store.flush()?;
        Ok(mission)
    }

    /// Every mission.
    pub fn missions(&self) -> Result<Vec<MissionRecord>, ServiceError> {
        Ok(self.store.missions()?)
    }

    /// One mission.
    pub fn mission(&self, id: &str) -> Result<MissionRecord, ServiceError> {
        check_name("mission", id)?;
        self.store
            .mission(id)?
            .ok_or_else(|| ServiceError::NotFound(format!("mission {id:?}")))
    }

    /// Appends in-situ samples to a mission, all or nothing, durable before
    /// it returns, and schedules retraining. Returns the mission's total.
    pub fn ingest_mission_samples(
        &self,
        id: &str,
        samples: Vec<Sample>,
    ) -> Result<usize, ServiceError> {
        let mission = self.mission(id)?;
        let samples = normalise_batch(Owner::Mission(&mission.id), samples)?;
        let total = self.store.append_mission_samples(id, &samples)?;
        self.store.flush()?;
        metrics::counter!("travd_ingested_samples_total", "owner" => "mission")
            .increment(samples.len() as u64);
        self.sample_events.stored(&mission.id, total);
        self.schedule_mission(&mission);
        Ok(total)
    }

    /// How many samples a mission holds.
    pub fn mission_sample_count(&self, id: &str) -> Result<usize, ServiceError> {
        self.mission(id)?;
        Ok(self.store.mission_sample_count(id)?)
    }

    /// One page of a mission's samples in arrival order: up to `limit`
    /// (default [`DEFAULT_SAMPLE_PAGE`], at most [`MAX_SAMPLE_PAGE`]) after
    /// the cursor `after` of an earlier page.
    pub fn mission_samples_page(
        &self,
        id: &str,
        after: Option<u64>,
        limit: Option<usize>,
    ) -> Result<SamplePage, ServiceError> {
        self.mission(id)?;
        let limit = limit.unwrap_or(DEFAULT_SAMPLE_PAGE);
        if !(1..=MAX_SAMPLE_PAGE).contains(&limit) {
            return Err(ServiceError::Invalid(format!(
                "limit must be from 1 to {MAX_SAMPLE_PAGE}, got {limit}"
            )));
        }
        let page = self.store.mission_samples_page(id, after, limit)?;
        let next = (page.len() == limit)
            .then(|| page.last().map(|(cursor, _)| *cursor))
            .flatten();
        Ok(SamplePage {
            samples: page.into_iter().map(|(_, s)| s).collect(),
            next,
            total: self.store.mission_sample_count(id)?,
        })
    }

    pub(super) fn model_index(
        &self,
        mission: &MissionRecord,
        index: &str,
    ) -> Result<Index, ServiceError> {
        let index = Index::parse(index)?;
        if !mission.indices.contains_key(&index) {
            return Err(ServiceError::NotFound(format!(
                "index {} in mission {}",
                index.name(),
                mission.id
            )));
        }
        Ok(index)
    }

    /// The current model of a mission's index.
    pub fn mission_model(
        &self,
        id: &str,
        index: &str,
        with_data: bool,
    ) -> Result<ModelView, ServiceError> {
        let mission = self.mission(id)?;
        let index = self.model_index(&mission, index)?;
        let state = self.models.get(id, index);
        let model = match &state.export {
            Some(e) if with_data => Some(e.as_ref().clone()),
            Some(e) => Some(crate::engine::export::ModelExport {
                training_data: None,
                ..e.as_ref().clone()
            }),
            None => None,
        }
        .map(|e| serde_json::to_value(e).map_err(|e| ServiceError::Internal(e.to_string())))
        .transpose()?;
        Ok(ModelView {
            version: state.version,
            status: state.status,
            trained_on: state.trained_on,
            error: state.error.clone(),
            trained_at: state.trained_at,
            history: state.history.clone(),
            model,
        })
    }

    /// Queues a retrain of each of the mission's indices (coalesced with
    /// what is queued); the current models keep answering meanwhile.
    pub(super) fn schedule_mission(&self, mission: &MissionRecord) {
        for &index in mission.indices.keys() {
            self.models.mark_training(&mission.id, index);
            self.trainer.submit(Job::Mission(mission.id.clone(), index));
        }
    }

    /// Trains a new version of one mission model (the trainer calls this on
    /// a blocking thread), persists it, then swaps it in.
    pub fn retrain(&self, id: &str, index: Index) -> Result<(), ServiceError> {
        let mission = self.mission(id)?;
        let previous = self.models.get(id, index);
        let have = self.store.mission_sample_count(id)?;
        if previous.model.is_some()
            && previous.trained_on == have
            && previous.source_versions == self.source_versions(&mission)?
        {
            // A retrain asked for while the last one ran, on data that one
            // already saw: nothing to learn, no new version.
            self.models.settle(id, index);
            return Ok(());
        }
        let mut versions = BTreeMap::new();
        let sources: Result<Vec<(String, Arc<GpModel>)>, ServiceError> = mission
            .sources
            .iter()
            .map(|s| {
                let r = self.reference(s, index)?;
                versions.insert(s.clone(), r.data_version);
                Ok((s.clone(), r.model))
            })
            .collect();
        let next = match sources {
            Ok(sources) => {
                let target = TargetSamples {
                    recent: self
                        .store
                        .recent_mission_samples(id, self.settings.max_target_samples)?,
                    stored: have,
                };
                train(&mission, index, &sources, versions, &target, &previous)
            }
            Err(e) => ModelState {
                status: ModelStatus::Failed,
                error: Some(format!("a source could not be fitted: {e}")),
                ..(*previous).clone()
            },
        };
        if next.version != previous.version
            && let Some(export) = &next.export
        {
            // Persist before anyone can read it: a restart answers with the
            // same version.
            self.store.put_mission_model(&MissionModelRecord {
                mission: id.to_string(),
                index,
                version: next.version,
                trained_on: next.trained_on,
                source_versions: next.source_versions.clone(),
                export: export.as_ref().clone(),
                history: next.history.clone(),
            })?;
            self.store.flush()?;
            metrics::gauge!("travd_model_version", "mission" => id.to_string(), "index" => index.name())
                .set(next.version as f64);
        }
        tracing::info!(mission = id, index = index.name(), version = next.version, status = ?next.status, "model trained");
        self.models.set(id, index, next);
        Ok(())
    }

    /// The current data version of each of the mission's sources.
    fn source_versions(
        &self,
        mission: &MissionRecord,
    ) -> Result<BTreeMap<String, u64>, ServiceError> {
        mission
            .sources
            .iter()
            .map(|s| Ok((s.clone(), self.domain_record(s)?.data_version)))
            .collect()
    }

    /// Loads the persisted mission models and queues what is stale: a
    /// model trained on fewer samples or older sources than the store now
    /// holds, a model never trained, a reference GPR never fitted.
    pub fn restore(&self) -> Result<(), ServiceError> {
        let mut restored = 0;
        for record in self.store.mission_models()? {
            let model = match record.export.to_model() {
                Ok(m) => m,
                Err(e) => {
                    tracing::warn!(mission = %record.mission, index = record.index.name(), error = %e, "a persisted model does not rebuild; it will be retrained");
                    continue;
                }
            };
            self.models.set(
                &record.mission,
                record.index,
                ModelState {
                    version: record.version,
                    status: ModelStatus::Ready,
                    trained_on: record.trained_on,
                    error: None,
                    model: Some(Arc::new(model)),
                    export: Some(Arc::new(record.export)),
                    trained_at: record.history.last().map(|h| h.trained_at),
                    source_versions: record.source_versions,
                    history: record.history,
                },
            );
            restored += 1;
        }
        let domains: BTreeMap<String, u64> = self
            .store
            .domains()?
            .into_iter()
            .map(|d| (d.name, d.data_version))
            .collect();
        for (name, version) in &domains {
            let fitted = [Index::Slip, Index::Power].iter().all(|&i| {
                self.store
                    .reference(name, i)
                    .ok()
                    .flatten()
                    .is_some_and(|r| r.data_version == *version)
            });
            if !fitted {
                self.trainer.submit(Job::Reference(name.clone()));
            }
        }
        let mut stale = 0;
        for mission in self.store.missions()? {
            let have = self.store.mission_sample_count(&mission.id)?;
            for &index in mission.indices.keys() {
                let state = self.models.get(&mission.id, index);
                let sources: BTreeMap<String, u64> = mission
                    .sources
                    .iter()
                    .filter_map(|s| domains.get(s).map(|v| (s.clone(), *v)))
                    .collect();
                let current = state.model.is_some()
                    && state.trained_on == have
                    && state.source_versions == sources;
                if !current && (have > 0 || state.model.is_some()) {
                    self.models.mark_training(&mission.id, index);
                    self.trainer.submit(Job::Mission(mission.id.clone(), index));
                    stale += 1;
                }
            }
        }
        tracing::info!(restored, stale, "persisted models loaded");
        Ok(())
    }
}

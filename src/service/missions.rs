//! Missions: creation, in-situ samples, and their models, retrained in the
//! background per (mission, index) and persisted so a restart answers with
//! the same versions.

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::domain::{
    Batch, DomainName, FieldError, Mission, MissionId, MissionModel, MissionSpec, SourceChoice,
};
use crate::samples::{Feature, Index};
use crate::store::JobClaim;
use travd_engine::gp::exact::GpModel;

use super::error::ServiceError;
use super::model_views::ModelDetail;
use super::models::{ModelState, ModelStatus};
use super::trainer::Job;
use super::training::{TargetSamples, train};
use super::views::{ModelView, SamplePage};
use super::{Ingested, Service};

/// What a retrain conditions on: the references it uses, and the data
/// version of every source of the mission (used or left out).
struct ModelSources {
    used: Vec<(String, Arc<GpModel>)>,
    versions: BTreeMap<String, u64>,
}

/// Samples a page holds when no limit is asked for.
pub const DEFAULT_SAMPLE_PAGE: usize = 1_000;
/// Most samples one page may hold.
pub const MAX_SAMPLE_PAGE: usize = 10_000;

impl Service {
    /// Creates a mission and returns it. What the spec cannot know (that
    /// its sources exist) is checked here.
    #[tracing::instrument(skip_all, fields(name = %spec.name))]
    pub fn create_mission(&self, spec: MissionSpec) -> Result<Mission, ServiceError> {
        let _change = self.library_change();
        let choice = match spec.sources {
            None => SourceChoice::Library,
            Some(named) => SourceChoice::Named(named),
        };
        let (sources, default_sources) =
            self.choose_sources(choice, &spec.features, &spec.indices)?;
        let mission = Mission {
            id: MissionId::from_sequence(self.store.next_mission_number()?),
            name: spec.name,
            sources,
            default_sources,
            indices: spec.indices,
            features: spec.features,
            seed: spec.seed,
        };
        self.store.put_mission(&mission)?;
        self.store.flush()?;
        Ok(mission)
    }

    /// The sources `choice` names, checked against the library (each
    /// exists; each has the mission's features; a named one has samples of
    /// every modelled index), and whether they are the library's default.
    pub(super) fn choose_sources(
        &self,
        choice: SourceChoice,
        features: &[Feature],
        indices: &BTreeMap<Index, crate::domain::IndexSettings>,
    ) -> Result<(Vec<DomainName>, bool), ServiceError> {
        let all: Vec<_> = self.store.domains()?.into_iter().map(|d| d.name).collect();
        let (sources, default_sources) = match choice {
            SourceChoice::Library => (all.clone(), true),
            SourceChoice::Named(named) => (named, false),
        };
        if sources.is_empty() {
            return Err(ServiceError::Conflict(
                "the library has no source domains yet: add one before creating a mission".into(),
            ));
        }
        if let Some((i, missing)) = sources.iter().enumerate().find(|(_, s)| !all.contains(s)) {
            // 404 like any other missing resource the request names.
            return Err(ServiceError::FieldNotFound(FieldError::new(
                format!("sources[{i}]"),
                format!("source domain {:?} does not exist", missing.as_str()),
            )));
        }
        self.check_source_features(&sources, features)?;
        if !default_sources {
            self.check_named_sources(&sources, indices)?;
        }
        Ok((sources, default_sources))
    }

    /// Refuses sources whose samples lack a feature the mission models,
    /// naming them: their references could not be fitted on it.
    fn check_source_features(
        &self,
        sources: &[DomainName],
        features: &[Feature],
    ) -> Result<(), ServiceError> {
        for &feature in features.iter().filter(|f| **f != Feature::PitchDeg) {
            let mut lacking = Vec::new();
            for s in sources {
                let samples = self.store.domain_samples(s.as_str())?;
                if samples.iter().any(|x| x.feature(feature).is_none()) {
                    lacking.push(s.as_str().to_string());
                }
            }
            if !lacking.is_empty() {
                // The request is well formed; the library's data do not
                // allow it (the same body succeeds once they do): 409.
                return Err(ServiceError::Conflict(format!(
                    "features: sources without {} on every sample: {} (leave them out or the feature)",
                    feature.name(),
                    lacking.join(", ")
                )));
            }
        }
        Ok(())
    }

    /// Refuses a named source without samples of a modelled index, naming
    /// it: its index's model could not be trained (a default source is
    /// left out instead).
    fn check_named_sources(
        &self,
        sources: &[DomainName],
        indices: &BTreeMap<Index, crate::domain::IndexSettings>,
    ) -> Result<(), ServiceError> {
        for (i, s) in sources.iter().enumerate() {
            let samples = self.store.domain_samples(s.as_str())?;
            if let Some(index) = indices
                .keys()
                .find(|&&index| !samples.iter().any(|x| x.value(index).is_some()))
            {
                return Err(ServiceError::FieldConflict(FieldError::new(
                    format!("sources[{i}]"),
                    format!(
                        "source domain {:?} has no {} samples: add some, or leave it out",
                        s.as_str(),
                        index.name()
                    ),
                )));
            }
        }
        Ok(())
    }

    /// Every mission (quarantined records left out: see `/readyz`).
    pub fn missions(&self) -> Result<Vec<Mission>, ServiceError> {
        Ok(self.store.missions()?)
    }

    /// One mission.
    pub fn mission(&self, id: &MissionId) -> Result<Mission, ServiceError> {
        if let Some(mission) = self.held_mission(id) {
            return Ok(mission);
        }
        let mission = self
            .store
            .mission(id.as_str())?
            .ok_or_else(|| ServiceError::NotFound(format!("mission {:?}", id.as_str())))?;
        self.keep_mission(&mission);
        Ok(mission)
    }

    /// The mission's record if this process holds it in memory.
    pub(super) fn held_mission(&self, id: &MissionId) -> Option<Mission> {
        self.missions
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .get(id.as_str())
            .cloned()
    }

    /// Appends in-situ samples to a mission, all or nothing, durable before
    /// it returns, and schedules retraining. Returns the mission's total.
    #[tracing::instrument(skip_all, fields(mission = id.as_str(), samples = batch.samples().len()))]
    pub fn ingest_mission_samples(
        &self,
        id: &MissionId,
        batch: Batch,
    ) -> Result<Ingested, ServiceError> {
        let mission = self.mission(id)?;
        // A sample without a feature the mission models could not train
        // it: refused with the batch, nothing stored.
        for (i, sample) in batch.samples().iter().enumerate() {
            if let Some(f) = mission
                .features
                .iter()
                .find(|f| sample.feature(**f).is_none())
            {
                return Err(ServiceError::Field(FieldError::new(
                    format!("samples[{i}].{}", f.name()),
                    format!("mission {id} models it; every sample needs it"),
                )));
            }
        }
        let appended = self.store.append_mission_samples(
            id.as_str(),
            batch.samples(),
            batch.receipt().as_ref(),
        )?;
        if appended.replayed {
            return Ok(Ingested::of(&batch, appended));
        }
        self.store.flush()?;
        metrics::counter!("travd_ingested_samples_total", "owner" => "mission")
            .increment(batch.len() as u64);
        self.sample_events.stored(id.as_str(), appended.total);
        self.schedule_mission(&mission);
        Ok(Ingested::of(&batch, appended))
    }

    /// How many samples a mission holds.
    pub fn mission_sample_count(&self, id: &MissionId) -> Result<usize, ServiceError> {
        self.mission(id)?;
        Ok(self.store.mission_sample_count(id.as_str())?)
    }

    /// One page of a mission's samples in arrival order: up to `limit`
    /// (default [`DEFAULT_SAMPLE_PAGE`], at most [`MAX_SAMPLE_PAGE`]) after
    /// the cursor `after` of an earlier page.
    pub fn mission_samples_page(
        &self,
        id: &MissionId,
        after: Option<u64>,
        limit: Option<usize>,
    ) -> Result<SamplePage, ServiceError> {
        self.mission(id)?;
        let limit = limit.unwrap_or(DEFAULT_SAMPLE_PAGE);
        if !(1..=MAX_SAMPLE_PAGE).contains(&limit) {
            return Err(ServiceError::Field(crate::domain::FieldError::new(
                "limit",
                format!("must be from 1 to {MAX_SAMPLE_PAGE}, got {limit}"),
            )));
        }
        // The total first, then the page up to it: samples are only
        // appended, each batch's with its count in one atomic write, so every
        // sample below the total is there to read and the page and its total
        // describe one state of the mission, however many batches land
        // between the two reads. (Read the other way round, a page could end
        // early with `next` absent and a total beyond it.)
        let total = self.store.mission_sample_count(id.as_str())?;
        let from = after.map_or(0, |cursor| cursor.saturating_add(1));
        let room = usize::try_from((total as u64).saturating_sub(from))
            .unwrap_or(usize::MAX)
            .min(limit);
        let page = if room == 0 {
            Vec::new()
        } else {
            self.store.mission_samples_page(id.as_str(), after, room)?
        };
        let next = page
            .last()
            .map(|(cursor, _)| *cursor)
            .filter(|cursor| cursor.saturating_add(1) < total as u64);
        Ok(SamplePage {
            samples: page.into_iter().map(|(_, s)| s).collect(),
            next,
            total,
        })
    }

    /// `index` if the mission models it.
    pub(super) fn model_index(
        &self,
        mission: &Mission,
        index: Index,
    ) -> Result<Index, ServiceError> {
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
        id: &MissionId,
        index: Index,
        with_data: bool,
    ) -> Result<ModelView, ServiceError> {
        let mission = self.mission(id)?;
        let index = self.model_index(&mission, index)?;
        let state = self.models.get(id.as_str(), index);
        let model = state
            .export
            .as_deref()
            .map(|e| ModelDetail::of(e, with_data));
        let left_out = match &state.export {
            Some(e) => mission
                .sources
                .iter()
                .filter(|s| !e.components.iter().any(|c| c.source == s.as_str()))
                .map(ToString::to_string)
                .collect(),
            None => Vec::new(),
        };
        Ok(ModelView {
            version: state.version,
            status: state.status,
            trained_on: state.trained_on,
            error: state.error.clone(),
            trained_at: state.trained_at,
            history: state.history.clone(),
            left_out,
            model,
        })
    }

    /// Queues a retrain of each of the mission's indices (coalesced with
    /// what is queued); the current models keep answering meanwhile.
    pub(super) fn schedule_mission(&self, mission: &Mission) {
        for &index in mission.indices.keys() {
            self.models.mark_training(mission.id.as_str(), index);
            self.submit(Job::Mission(mission.id.clone(), index));
        }
    }

    /// Trains a new version of one mission model under `claim`, this
    /// process's claim on the job (the trainer calls this on a blocking
    /// thread), persists it unless the claim went to another replica
    /// meanwhile, then swaps it in.
    #[tracing::instrument(skip_all, fields(mission = id.as_str(), index = index.name()))]
    pub fn retrain(
        &self,
        id: &MissionId,
        index: Index,
        claim: &JobClaim,
    ) -> Result<(), ServiceError> {
        // Registered first: a deletion from here on, while the sources are
        // still being fitted too, stops the training.
        let running = self.running.start(id.as_str());
        // Read from the store, not the kept copy: a change made on another
        // replica may not have reached this one's copy yet.
        let Some(mission) = self.store.mission(id.as_str())? else {
            tracing::info!(
                mission = id.as_str(),
                "the mission was deleted; nothing to train"
            );
            return Ok(());
        };
        self.keep_mission(&mission);
        let Some(&settings) = mission.indices.get(&index) else {
            return Ok(());
        };
        let id = id.as_str();
        if self.store.shared() {
            // Another replica may have trained since this one last heard:
            // go on from the newest version written.
            self.refresh_model(id, index)?;
        }
        let previous = self.models.get(id, index);
        let have = self.store.mission_sample_count(id)?;
        if previous.model.is_some()
            && previous.trained_on == have
            && previous.trained_with(&settings)
            && previous.source_versions == self.source_versions(&mission)?
        {
            // A retrain asked for while the last one ran, on data that one
            // already saw: nothing to learn, no new version.
            self.models.settle(id, index);
            return Ok(());
        }
        let sources = self.model_sources(&mission, index);
        let next = match sources {
            Ok(sources) if sources.used.is_empty() => ModelState {
                status: ModelStatus::InsufficientData,
                error: Some(format!("no source domain has {} samples yet", index.name())),
                ..(*previous).clone()
            },
            Ok(ModelSources { used, versions }) => {
                let target = TargetSamples {
                    recent: self
                        .store
                        .recent_mission_samples(id, self.settings.max_target_samples)?,
                    stored: have,
                };
                running
                    .cancel
                    .run(|| train(&mission, index, &used, versions, &target, &previous))
            }
            Err(e) => ModelState {
                status: ModelStatus::Failed,
                error: Some(format!("a source could not be fitted: {e}")),
                ..(*previous).clone()
            },
        };
        if !self.publish(&mission, index, &previous, &next, claim)? {
            return Ok(());
        }
        tracing::info!(mission = id, index = index.name(), version = next.version, status = ?next.status, "model trained");
        self.models.set(id, index, next);
        Ok(())
    }

    /// Persists a new version before anyone can read it (a restart answers
    /// with the same version); true if `next` is to be served: false when
    /// the mission was deleted meanwhile, or another replica wrote this
    /// version first or took the job over (then what it wrote is served).
    fn publish(
        &self,
        mission: &Mission,
        index: Index,
        previous: &ModelState,
        next: &ModelState,
        claim: &JobClaim,
    ) -> Result<bool, ServiceError> {
        let id = mission.id.as_str();
        let Some(export) = next
            .export
            .as_ref()
            .filter(|_| next.version != previous.version)
        else {
            // Nothing to write; the state of a deleted mission is not kept.
            return Ok(self.store.mission(id)?.is_some());
        };
        let written = self.store.put_mission_model(
            &MissionModel {
                mission: mission.id.clone(),
                index,
                version: next.version,
                trained_on: next.trained_on,
                source_versions: next.source_versions.clone(),
                export: export.as_ref().clone(),
                history: next.history.clone(),
            },
            Some(claim),
        );
        match written {
            Err(crate::store::StoreError::NoMission(_)) => {
                tracing::info!(
                    mission = id,
                    index = index.name(),
                    "the mission was deleted while it trained; nothing published"
                );
                Ok(false)
            }
            Err(e @ crate::store::StoreError::Fenced { .. }) => {
                tracing::warn!(
                    mission = id,
                    index = index.name(),
                    version = next.version,
                    reason = %e,
                    "this replica lost the job while it trained; its model is not published"
                );
                self.refresh_model(id, index)?;
                Ok(false)
            }
            Err(crate::store::StoreError::VersionTaken { .. }) => {
                tracing::info!(
                    mission = id,
                    index = index.name(),
                    version = next.version,
                    "another replica wrote this version first"
                );
                self.refresh_model(id, index)?;
                Ok(false)
            }
            written => {
                written?;
                self.store.flush()?;
                metrics::gauge!("travd_model_version", "mission" => id.to_string(), "index" => index.name())
                    .set(next.version as f64);
                Ok(true)
            }
        }
    }

    /// The references a retrain of `index` conditions on, and the data
    /// version of every source of the mission: a default source without
    /// samples of `index` is left out, its version kept so that its first
    /// samples bring it in.
    fn model_sources(&self, mission: &Mission, index: Index) -> Result<ModelSources, ServiceError> {
        let mut used = Vec::new();
        let mut versions = BTreeMap::new();
        for s in &mission.sources {
            match self.reference_on(s.as_str(), index, &mission.features) {
                Ok(r) => {
                    versions.insert(s.to_string(), r.data_version);
                    used.push((s.to_string(), r.model));
                }
                Err(ServiceError::NoSamples { .. }) if mission.default_sources => {
                    versions.insert(s.to_string(), self.domain_record(s.as_str())?.data_version);
                }
                Err(e) => return Err(e),
            }
        }
        Ok(ModelSources { used, versions })
    }

    /// The current data version of each of the mission's sources.
    fn source_versions(&self, mission: &Mission) -> Result<BTreeMap<String, u64>, ServiceError> {
        mission
            .sources
            .iter()
            .map(|s| Ok((s.to_string(), self.domain_record(s.as_str())?.data_version)))
            .collect()
    }
}

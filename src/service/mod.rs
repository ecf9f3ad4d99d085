//! The use cases both transports share: the source library, missions, ingest,
//! background retraining and queries. Knows the store only as [`Store`].

pub mod error;
pub mod models;
pub mod names;
pub mod references;
pub mod trainer;
pub mod training;

use std::collections::BTreeMap;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::engine::data::points;
use crate::engine::gpr::GpModel;
use crate::engine::risk::{RiskLabel, check_probability, cvar, label, p_risk};
use crate::engine::summary::{PointSummary, summarize};
use crate::samples::{Feature, Index, Sample};
use crate::store::{DomainRecord, IndexSettings, MissionRecord, Store};

pub use error::ServiceError;
use models::{ModelRegistry, ModelState, ModelStatus};
use names::check_name;
use references::ReferenceCache;

/// Most points one query may ask for.
pub const MAX_QUERY_POINTS: usize = 10_000;
/// Most samples one ingest batch may carry.
pub const MAX_BATCH: usize = 100_000;

/// A domain as listed.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DomainSummary {
    /// Name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Measured samples.
    pub n_samples: usize,
    /// Anchors.
    pub n_anchors: usize,
    /// Provenance.
    pub provenance: Option<String>,
}

/// What a client sends to create a mission.
#[derive(Debug, Clone, Deserialize)]
pub struct NewMission {
    /// Human name.
    pub name: String,
    /// Sources (default: every domain).
    #[serde(default)]
    pub sources: Option<Vec<String>>,
    /// Indices to model (default: slip and power with lam_th 0.8).
    #[serde(default)]
    pub indices: Option<BTreeMap<Index, IndexSettings>>,
    /// Features (only pitch_deg is supported so far).
    #[serde(default)]
    pub features: Option<Vec<Feature>>,
    /// Seed.
    #[serde(default)]
    pub seed: u64,
}

/// A model as the API shows it.
#[derive(Debug, Clone, Serialize)]
pub struct ModelView {
    /// Version (0 before the first model).
    pub version: u64,
    /// Status.
    pub status: ModelStatus,
    /// Target samples of the current version.
    pub trained_on: usize,
    /// Why training failed or could not run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The model export, without or with training data.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<serde_json::Value>,
}

/// Predictions at query points.
#[derive(Debug, Clone, Serialize)]
pub struct Prediction {
    /// Version of the model that answered.
    pub model_version: u64,
    /// One per point.
    pub points: Vec<PointSummary>,
}

/// Risk at one point.
#[derive(Debug, Clone, Serialize)]
pub struct PointRisk {
    /// Features.
    pub x: Vec<f64>,
    /// P(y >= y_threshold).
    pub p_risk: f64,
    /// High or Low at p_threshold.
    pub label: RiskLabel,
    /// CVaR at the requested level, when asked.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cvar: Option<f64>,
}

/// Risk at query points.
#[derive(Debug, Clone, Serialize)]
pub struct RiskAnswer {
    /// Version of the model that answered.
    pub model_version: u64,
    /// One per point.
    pub points: Vec<PointRisk>,
}

/// The application core.
pub struct Service {
    store: Arc<dyn Store>,
    models: ModelRegistry,
    references: ReferenceCache,
    retrain: trainer::TrainerHandle,
}

impl Service {
    /// A service over `store`; `retrain` receives the missions to retrain.
    pub fn new(store: Arc<dyn Store>, retrain: trainer::TrainerHandle) -> Self {
        Self {
            store,
            models: ModelRegistry::default(),
            references: ReferenceCache::default(),
            retrain,
        }
    }

    /// The store (for the trainer and for shutdown).
    pub fn store(&self) -> &Arc<dyn Store> {
        &self.store
    }

    /// Every domain.
    pub fn domains(&self) -> Result<Vec<DomainSummary>, ServiceError> {
        self.store
            .domains()?
            .into_iter()
            .map(|d| {
                Ok(DomainSummary {
                    n_samples: self.store.domain_samples(&d.name)?.len(),
                    n_anchors: d.anchors.len(),
                    name: d.name,
                    description: d.description,
                    provenance: d.provenance,
                })
            })
            .collect()
    }

    /// Creates or updates a domain's description and anchors.
    pub fn put_domain(
        &self,
        name: &str,
        description: String,
        anchors: Vec<Sample>,
    ) -> Result<DomainRecord, ServiceError> {
        check_name("domain", name)?;
        let anchors: Vec<Sample> = anchors
            .into_iter()
            .map(|mut a| {
                a.domain = name.to_string();
                a.anchor = true;
                a.validate().map(|_| a)
            })
            .collect::<Result<_, _>>()?;
        let provenance = self.store.domain(name)?.and_then(|d| d.provenance);
        let record = DomainRecord {
            name: name.to_string(),
            description,
            anchors,
            provenance,
        };
        self.store.put_domain(&record)?;
        self.store.flush()?;
        self.domain_changed(name);
        Ok(record)
    }

    fn domain_record(&self, name: &str) -> Result<DomainRecord, ServiceError> {
        check_name("domain", name)?;
        self.store
            .domain(name)?
            .ok_or_else(|| ServiceError::NotFound(format!("domain {name:?}")))
    }

    /// Appends measured samples to a domain (created on first use), all or
    /// nothing, durable before it returns.
    pub fn ingest_domain_samples(
        &self,
        name: &str,
        samples: Vec<Sample>,
    ) -> Result<usize, ServiceError> {
        check_name("domain", name)?;
        let samples = normalise_batch(name, samples, "domain")?;
        if self.store.domain(name)?.is_none() {
            self.store.put_domain(&DomainRecord {
                name: name.into(),
                description: String::new(),
                anchors: vec![],
                provenance: None,
            })?;
        }
        let total = self.store.append_domain_samples(name, &samples)?;
        self.store.flush()?;
        self.domain_changed(name);
        Ok(total)
    }

    /// A domain's measured samples.
    pub fn domain_samples(&self, name: &str) -> Result<Vec<Sample>, ServiceError> {
        self.domain_record(name)?;
        Ok(self.store.domain_samples(name)?)
    }

    /// Deletes a domain.
    pub fn delete_domain(&self, name: &str) -> Result<(), ServiceError> {
        check_name("domain", name)?;
        if !self.store.delete_domain(name)? {
            return Err(ServiceError::NotFound(format!("domain {name:?}")));
        }
        self.store.flush()?;
        self.domain_changed(name);
        Ok(())
    }

    /// The reference GPR of a domain, refitted when its data changed.
    pub fn reference(&self, name: &str, index: Index) -> Result<Arc<GpModel>, ServiceError> {
        if let Some(m) = self.references.get(name, index) {
            return Ok(m);
        }
        let generation = self.references.generation(name);
        let domain = self.domain_record(name)?;
        let samples = self.store.domain_samples(name)?;
        let model = Arc::new(training::fit_reference(&domain, &samples, index, 0)?);
        self.references
            .insert(name, index, generation, model.clone());
        Ok(model)
    }

    fn domain_changed(&self, name: &str) {
        self.references.invalidate(name);
        if let Ok(missions) = self.store.missions() {
            for m in missions
                .into_iter()
                .filter(|m| m.sources.iter().any(|s| s == name))
            {
                self.retrain.nudge(&m.id);
            }
        }
    }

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
        let samples = normalise_batch(&mission.id, samples, "mission")?;
        let total = self.store.append_mission_samples(id, &samples)?;
        self.store.flush()?;
        self.retrain.nudge(id);
        Ok(total)
    }

    /// A mission's samples.
    pub fn mission_samples(&self, id: &str) -> Result<Vec<Sample>, ServiceError> {
        self.mission(id)?;
        Ok(self.store.mission_samples(id)?)
    }

    fn model_index(&self, mission: &MissionRecord, index: &str) -> Result<Index, ServiceError> {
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
            Some(e) if with_data => Some(
                serde_json::to_value(e.as_ref())
                    .map_err(|e| ServiceError::Internal(e.to_string()))?,
            ),
            Some(e) => {
                let mut bare = e.as_ref().clone();
                bare.training_data = None;
                Some(
                    serde_json::to_value(bare)
                        .map_err(|e| ServiceError::Internal(e.to_string()))?,
                )
            }
            None => None,
        };
        Ok(ModelView {
            version: state.version,
            status: state.status,
            trained_on: state.trained_on,
            error: state.error.clone(),
            model,
        })
    }

    fn ready_model(&self, id: &str, index: &str) -> Result<(Arc<ModelState>, Index), ServiceError> {
        let mission = self.mission(id)?;
        let index = self.model_index(&mission, index)?;
        let state = self.models.get(id, index);
        if state.model.is_none() {
            let why = state
                .error
                .clone()
                .unwrap_or_else(|| "no model has been trained yet".into());
            return Err(ServiceError::NotReady(format!(
                "{} model of mission {id}: {why}",
                index.name()
            )));
        }
        Ok((state, index))
    }

    /// Predictive distributions at `x` (one row of features per point).
    pub fn predict(
        &self,
        id: &str,
        index: &str,
        x: &[Vec<f64>],
        y_threshold: f64,
    ) -> Result<Prediction, ServiceError> {
        let (state, _) = self.ready_model(id, index)?;
        let q = query(x)?;
        let model = state
            .model
            .as_ref()
            .ok_or_else(|| ServiceError::Internal("model vanished".into()))?;
        let p = model.predict(q.as_ref())?;
        Ok(Prediction {
            model_version: state.version,
            points: summarize(&p, q.as_ref(), y_threshold),
        })
    }

    /// Risk at `x` (method.md §6).
    pub fn risk(
        &self,
        id: &str,
        index: &str,
        x: &[Vec<f64>],
        y_threshold: f64,
        p_threshold: f64,
        cvar_alpha: Option<f64>,
    ) -> Result<RiskAnswer, ServiceError> {
        check_probability("p_threshold", p_threshold)?;
        if !y_threshold.is_finite() {
            return Err(ServiceError::Invalid("y_threshold must be finite".into()));
        }
        let (state, _) = self.ready_model(id, index)?;
        let q = query(x)?;
        let model = state
            .model
            .as_ref()
            .ok_or_else(|| ServiceError::Internal("model vanished".into()))?;
        let p = model.predict(q.as_ref())?;
        let points = (0..p.len())
            .map(|i| {
                let obs = p.observation(i);
                let risk = p_risk(&obs, y_threshold);
                Ok(PointRisk {
                    x: x[i].clone(),
                    p_risk: risk,
                    label: label(risk, p_threshold),
                    cvar: cvar_alpha.map(|a| cvar(&obs, a)).transpose()?,
                })
            })
            .collect::<Result<_, ServiceError>>()?;
        Ok(RiskAnswer {
            model_version: state.version,
            points,
        })
    }

    /// Changes of any mission model, for watchers.
    pub fn subscribe_models(&self) -> tokio::sync::broadcast::Receiver<(String, Index)> {
        self.models.subscribe()
    }

    /// Retrains every index of a mission now (the trainer calls this on a
    /// blocking thread). Readers keep the previous version meanwhile.
    pub fn retrain_mission(&self, id: &str) -> Result<(), ServiceError> {
        let mission = self.mission(id)?;
        let target = self.store.mission_samples(id)?;
        for &index in mission.indices.keys() {
            self.models.mark_training(id, index);
            let previous = self.models.get(id, index);
            let sources: Result<Vec<(String, Arc<GpModel>)>, ServiceError> = mission
                .sources
                .iter()
                .map(|s| Ok((s.clone(), self.reference(s, index)?)))
                .collect();
            let next = match sources {
                Ok(sources) => training::train(&mission, index, &sources, &target, &previous),
                Err(e) => ModelState {
                    status: ModelStatus::Failed,
                    error: Some(e.to_string()),
                    ..(*previous).clone()
                },
            };
            tracing::info!(mission = id, index = index.name(), version = next.version, status = ?next.status, "model trained");
            self.models.set(id, index, next);
        }
        Ok(())
    }
}

fn query(x: &[Vec<f64>]) -> Result<faer::Mat<f64>, ServiceError> {
    if x.len() > MAX_QUERY_POINTS {
        return Err(ServiceError::Invalid(format!(
            "{} query points; at most {MAX_QUERY_POINTS}",
            x.len()
        )));
    }
    if x.iter().any(|r| r.len() != 1) {
        return Err(ServiceError::Invalid(
            "each query point is [pitch_deg]".into(),
        ));
    }
    Ok(points(x)?)
}

/// Validates a batch for an owner: sets missing domain labels, refuses
/// anchors (they are set with the domain) and invalid samples.
fn normalise_batch(
    owner: &str,
    samples: Vec<Sample>,
    kind: &str,
) -> Result<Vec<Sample>, ServiceError> {
    if samples.is_empty() {
        return Err(ServiceError::Invalid("the batch holds no samples".into()));
    }
    if samples.len() > MAX_BATCH {
        return Err(ServiceError::Invalid(format!(
            "{} samples in one batch; at most {MAX_BATCH}",
            samples.len()
        )));
    }
    samples
        .into_iter()
        .enumerate()
        .map(|(i, mut s)| {
            if s.anchor {
                return Err(ServiceError::Invalid(format!(
                    "sample {i} is an anchor; set anchors with the domain"
                )));
            }
            if kind == "domain" && !s.domain.is_empty() && s.domain != owner {
                return Err(ServiceError::Invalid(format!(
                    "sample {i} says domain {:?}, posted to {owner:?}",
                    s.domain
                )));
            }
            if s.domain.is_empty() {
                s.domain = owner.to_string();
            }
            s.validate()
                .map_err(|e| ServiceError::Invalid(format!("sample {i}: {e}")))?;
            Ok(s)
        })
        .collect()
}

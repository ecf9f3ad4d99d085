//! The model export: everything needed to recompute an MS-TGPR model's
//! predictions independently (with the training data), in the JSON shape the
//! CLI prints and the service returns.

use std::collections::BTreeMap;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::data::{Dataset, Normalization};
use super::error::{EngineError, Result};
use super::gpr::GpModel;
use super::kernel::{Kernel, KernelKind};
use super::learning::LearningResult;
use super::mstgpr::MsTgpr;
use super::transfer::TransferPrior;

/// One source component of the export.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComponentExport {
    /// Source domain.
    pub source: String,
    /// Similarity lambda.
    pub lambda: f64,
    /// Mixture weight.
    pub weight: f64,
    /// The source's output normalisation.
    pub normalization: Normalization,
    /// Source kernel hyperparameters (normalised units).
    pub hyperparameters: Kernel,
    /// Source noise variance (normalised units).
    pub noise_variance: f64,
}

/// A training set in the export; `anchor` marks artificial samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DataExport {
    /// Inputs, one row per sample.
    pub x: Vec<Vec<f64>>,
    /// Outputs (physical units).
    pub y: Vec<f64>,
    /// Which samples are artificial anchors.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub anchor: Vec<bool>,
}

impl DataExport {
    /// Exports a data set.
    pub fn of(data: &Dataset) -> Self {
        let anchor = if data.artificial().iter().any(|&a| a) {
            data.artificial().to_vec()
        } else {
            Vec::new()
        };
        Self {
            x: data.rows(),
            y: data.y().to_vec(),
            anchor,
        }
    }

    /// Back to a validated data set.
    pub fn to_dataset(&self) -> Result<Dataset> {
        if self.anchor.is_empty() {
            Dataset::new(&self.x, &self.y)
        } else {
            Dataset::with_artificial(&self.x, &self.y, &self.anchor)
        }
    }
}

/// The exact training sets a model was conditioned on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingDataExport {
    /// Per source, its reference GPR's training set (anchors marked).
    pub sources: BTreeMap<String, DataExport>,
    /// The target training set.
    pub target: DataExport,
}

/// How the model was searched for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchExport {
    /// Random lambda vectors tried.
    pub lambda_candidates: usize,
    /// sigma_T values tried (physical).
    pub sigma_grid: Vec<f64>,
    /// CV folds.
    pub folds: usize,
}

/// The model export.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelExport {
    /// Traversability index, e.g. `slip`.
    pub index: String,
    /// Kernel family of the components.
    pub kernel: KernelKind,
    /// Feature names, in input order.
    pub features: Vec<String>,
    /// Which learning method produced it.
    pub method: String,
    /// Target noise sd (physical units).
    pub sigma_t: f64,
    /// lam_th.
    pub lambda_threshold: f64,
    /// CV log-likelihood reached.
    pub objective: f64,
    /// Seed of the search.
    pub seed: u64,
    /// Search sizes.
    pub search: SearchExport,
    /// One per source, weight 0 below the threshold.
    pub components: Vec<ComponentExport>,
    /// Number of target training samples.
    pub n_target: usize,
    /// The exact training sets, when requested.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training_data: Option<TrainingDataExport>,
}

/// Labels the export carries that the engine does not know by itself.
#[derive(Debug, Clone)]
pub struct ExportLabels {
    /// Index name.
    pub index: String,
    /// Feature names.
    pub features: Vec<String>,
    /// lam_th used.
    pub lambda_threshold: f64,
}

impl ModelExport {
    /// Exports a learned model; `sources` are the models it was learned
    /// from (same order), `target` its target training set.
    pub fn from_learning(
        result: &LearningResult,
        sources: &[(String, Arc<GpModel>)],
        target: &Dataset,
        labels: &ExportLabels,
        with_data: bool,
    ) -> Result<Self> {
        let weights = result.model.sources();
        let model_of = |name: &str| {
            sources
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, m)| m)
                .ok_or_else(|| EngineError::InvalidExport {
                    reason: format!("component of source {name} has no source model"),
                })
        };
        let kernel = sources
            .first()
            .map(|(_, m)| m.kernel().kind())
            .ok_or(EngineError::Empty {
                what: "source list",
            })?;
        // A source may give several components (one per lam under `marginal`).
        let components = weights
            .iter()
            .map(|w| {
                let m = model_of(&w.source)?;
                Ok(ComponentExport {
                    source: w.source.clone(),
                    lambda: w.lambda,
                    weight: w.weight,
                    normalization: m.normalization(),
                    hyperparameters: m.kernel().clone(),
                    noise_variance: m.noise_variance(),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let training_data = with_data.then(|| TrainingDataExport {
            sources: sources
                .iter()
                .map(|(name, m)| (name.clone(), DataExport::of(m.data())))
                .collect(),
            target: DataExport::of(target),
        });
        Ok(Self {
            index: labels.index.clone(),
            kernel,
            features: labels.features.clone(),
            method: result.method.name().to_string(),
            sigma_t: result.sigma_t,
            lambda_threshold: labels.lambda_threshold,
            objective: result.objective,
            seed: result.seed,
            search: SearchExport {
                lambda_candidates: result.lambda_candidates,
                sigma_grid: result.sigma_grid.clone(),
                folds: result.folds,
            },
            components,
            n_target: target.len(),
            training_data,
        })
    }

    /// Rebuilds the model from the export and its training data, without
    /// refitting anything: the check that an export is complete.
    pub fn to_model(&self) -> Result<MsTgpr> {
        let data = self
            .training_data
            .as_ref()
            .ok_or_else(|| EngineError::InvalidExport {
                reason: "no training_data: export with data to recompute predictions".into(),
            })?;
        let target = data.target.to_dataset()?;
        if target.len() != self.n_target {
            return Err(EngineError::InvalidExport {
                reason: format!(
                    "n_target {} but {} target samples",
                    self.n_target,
                    target.len()
                ),
            });
        }
        let mut priors = Vec::with_capacity(self.components.len());
        for c in &self.components {
            if c.hyperparameters.kind() != self.kernel {
                return Err(EngineError::InvalidExport {
                    reason: format!(
                        "component {} has a {:?} kernel, model says {:?}",
                        c.source,
                        c.hyperparameters.kind(),
                        self.kernel
                    ),
                });
            }
            let source_data =
                data.sources
                    .get(&c.source)
                    .ok_or_else(|| EngineError::InvalidExport {
                        reason: format!("no training data for source {}", c.source),
                    })?;
            let model = GpModel::new(
                source_data.to_dataset()?,
                c.hyperparameters.clone(),
                c.noise_variance,
                c.normalization,
            )?;
            priors.push(TransferPrior::new(Arc::new(model), target.x())?);
        }
        let names: Vec<String> = self.components.iter().map(|c| c.source.clone()).collect();
        let lambdas: Vec<f64> = self.components.iter().map(|c| c.lambda).collect();
        let weights: Vec<f64> = self.components.iter().map(|c| c.weight).collect();
        MsTgpr::with_weights(
            &priors,
            &names,
            &lambdas,
            &weights,
            self.sigma_t,
            target.y(),
        )
    }
}

/// A single GP (a source's reference GPR) with the data it was conditioned
/// on: enough to rebuild it exactly with [`GpExport::to_model`], without
/// refitting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GpExport {
    /// Kernel hyperparameters (normalised units).
    pub hyperparameters: Kernel,
    /// Noise variance (normalised units).
    pub noise_variance: f64,
    /// Output normalisation.
    pub normalization: Normalization,
    /// Log marginal likelihood at these hyperparameters (normalised units).
    pub log_marginal_likelihood: f64,
    /// The training set, anchors marked.
    pub data: DataExport,
}

impl GpExport {
    /// Exports a conditioned GP.
    pub fn of(model: &GpModel) -> Self {
        Self {
            hyperparameters: model.kernel().clone(),
            noise_variance: model.noise_variance(),
            normalization: model.normalization(),
            log_marginal_likelihood: model.log_marginal_likelihood(),
            data: DataExport::of(model.data()),
        }
    }

    /// Conditions the GP again on the exported data (eq. 5); the result
    /// predicts exactly as the exported model did.
    pub fn to_model(&self) -> Result<GpModel> {
        GpModel::new(
            self.data.to_dataset()?,
            self.hyperparameters.clone(),
            self.noise_variance,
            self.normalization,
        )
    }
}

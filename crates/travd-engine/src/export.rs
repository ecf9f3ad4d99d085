//! The model export: everything needed to recompute an MS-TGPR model's
//! predictions independently (with the training data), in the JSON shape the
//! CLI prints and the service returns.

use std::collections::BTreeMap;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::base::data::{Dataset, Normalization, points};
use crate::base::error::{EngineError, Result};
use crate::base::support::InputBox;
use crate::gp::exact::{Conditioning, GpModel};
use crate::gp::noise_growth::{GrownNoiseWeight, NoiseGrowth};
use crate::gp::sparse::{Basis, SparsePosterior, SparseSummary};
use crate::kernels::kernel::{Kernel, KernelKind};
use crate::learning::search::LearningResult;
use crate::mixture::mstgpr::MsTgpr;
use crate::transfer::prior::TransferPrior;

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
    /// How the target noise grows with the inputs under this source
    /// (method.md §10.2), per feature; absent: not at all.
    #[serde(default, skip_serializing_if = "NoiseGrowth::is_none")]
    pub noise_growth: NoiseGrowth,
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

/// What a sparse source (method.md §9) is conditioned on: its basis and
/// the summary of its data, in normalised output units. With the
/// hyperparameters beside it this rebuilds the posterior exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SparseExport {
    /// Inducing inputs, one row each; empty for the linear kernel's exact
    /// weight-space basis `[sqrt(a3), sqrt(a4) x]`.
    pub inducing: Vec<Vec<f64>>,
    /// Jitter added to `K_UU`'s diagonal (absolute).
    pub jitter: f64,
    /// Samples summarised.
    pub n: usize,
    /// `Phi = sum_i psi(x_i) psi(x_i)^T`, row by row.
    pub phi: Vec<Vec<f64>>,
    /// `b = sum_i psi(x_i) y~_i`.
    pub b: Vec<f64>,
    /// `sum_i y~_i^2`.
    pub yty: f64,
    /// `sum_i k(x_i, x_i)`.
    pub trace_kff: f64,
    /// The box of the summarised measured inputs (method.md §12); absent
    /// in an export from before travd kept it, then covering nothing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub support: Option<InputBox>,
}

impl SparseExport {
    /// Exports a sparse posterior with the box of its measured inputs.
    pub fn of(posterior: &SparsePosterior, support: Option<&InputBox>) -> Self {
        let s = posterior.summary();
        let m = s.b.len();
        Self {
            inducing: posterior
                .basis()
                .inducing()
                .map(|u| {
                    (0..u.nrows())
                        .map(|i| (0..u.ncols()).map(|j| u[(i, j)]).collect())
                        .collect()
                })
                .unwrap_or_default(),
            jitter: posterior.requested_jitter(),
            n: s.n,
            phi: (0..m)
                .map(|i| (0..m).map(|j| s.phi[(i, j)]).collect())
                .collect(),
            b: s.b.clone(),
            yty: s.yty,
            trace_kff: s.trace_kff,
            support: support.cloned(),
        }
    }

    /// Rebuilds the sparse GP under the given hyperparameters.
    pub fn to_model(
        &self,
        kernel: Kernel,
        noise_variance: f64,
        normalization: Normalization,
    ) -> Result<GpModel> {
        let m = self.b.len();
        if self.phi.len() != m || self.phi.iter().any(|r| r.len() != m) {
            return Err(EngineError::InvalidExport {
                reason: format!("sparse phi must be {m} x {m}"),
            });
        }
        let (basis, dim) = if self.inducing.is_empty() {
            (Basis::LinearWeights, m.saturating_sub(1))
        } else {
            let u = points(&self.inducing)?;
            let d = u.ncols();
            match kernel {
                Kernel::LinearSe(_) => (Basis::LineAndInducing(u), d),
                _ => (Basis::Inducing(u), d),
            }
        };
        let summary = SparseSummary {
            n: self.n,
            phi: faer::Mat::from_fn(m, m, |i, j| self.phi[i][j]),
            b: self.b.clone(),
            yty: self.yty,
            trace_kff: self.trace_kff,
        };
        basis.validate(&kernel, dim)?;
        let posterior = SparsePosterior::new(&kernel, noise_variance, basis, self.jitter, summary)?;
        Ok(
            GpModel::sparse(kernel, noise_variance, normalization, dim, posterior)?
                .with_support(self.support.clone()),
        )
    }
}

/// A source's training data in an export: its samples, or for a sparse
/// source its summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum SourceDataExport {
    /// A sparse source's basis and summary.
    Sparse(SparseExport),
    /// An exact source's training set (anchors marked).
    Exact(DataExport),
}

impl SourceDataExport {
    /// What `model` is conditioned on.
    pub fn of(model: &GpModel) -> Self {
        match model.conditioning() {
            Conditioning::Exact(data) => Self::Exact(DataExport::of(data)),
            Conditioning::Sparse(p) => Self::Sparse(SparseExport::of(p, model.support())),
        }
    }

    /// Conditions a GP with these hyperparameters on it again.
    pub fn to_model(
        &self,
        kernel: Kernel,
        noise_variance: f64,
        normalization: Normalization,
    ) -> Result<GpModel> {
        match self {
            Self::Exact(data) => {
                GpModel::new(data.to_dataset()?, kernel, noise_variance, normalization)
            }
            Self::Sparse(s) => s.to_model(kernel, noise_variance, normalization),
        }
    }
}

/// The exact training sets a model was conditioned on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingDataExport {
    /// Per source, its reference GPR's training set (anchors marked), or
    /// its sparse summary.
    pub sources: BTreeMap<String, SourceDataExport>,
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
    /// Target samples of the last search over the whole sigma_T grid (the
    /// model's own `n_target` when it searched the grid; smaller when it
    /// searched around its previous model's sigma_T, method.md §8.5).
    #[serde(default)]
    pub full_search_samples: usize,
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
    /// One per (source, lambda); under every method but `marginal_open`
    /// a component below the threshold has weight 0.
    pub components: Vec<ComponentExport>,
    /// The weight of the components with lambda below `lambda_threshold`:
    /// how much of the mixture says no source is similar (method.md
    /// §10.1). 0 for the guarded methods; records written before it was
    /// exported are guarded, so it reads as 0 there too.
    #[serde(default)]
    pub dissimilar_weight: f64,
    /// The weight on target noise that grows beyond the target's samples as
    /// each component's source's does (method.md §10.2): every component
    /// is predicted with the noise at its fitted level and grown, its
    /// weight split this way. Absent in records from before it, which are
    /// rebuilt as they were learned: 0.
    #[serde(default)]
    pub grown_noise_weight: f64,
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
                    source: w.source.to_string(),
                    lambda: w.lambda,
                    weight: w.weight,
                    normalization: m.normalization(),
                    hyperparameters: m.kernel().clone(),
                    noise_variance: m.noise_variance(),
                    noise_growth: m.noise_growth().clone(),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let training_data = with_data.then(|| TrainingDataExport {
            sources: sources
                .iter()
                .map(|(name, m)| (name.clone(), SourceDataExport::of(m)))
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
                full_search_samples: result.full_search_samples,
            },
            components,
            dissimilar_weight: result.model.weight_below(labels.lambda_threshold),
            grown_noise_weight: result.model.grown_noise().get(),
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
        // A source's components (one per lam under `marginal`) share one
        // model and its prior (V_T is O(n_S^2 n_T)), so the query path
        // also computes its terms once (§8.1).
        let mut shared: std::collections::HashMap<&str, TransferPrior> =
            std::collections::HashMap::new();
        let points = crate::transfer::basis_form::TargetPoints::of(target.x());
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
            let same = |m: &GpModel| {
                m.kernel() == &c.hyperparameters
                    && m.noise_variance() == c.noise_variance
                    && m.normalization() == c.normalization
                    && m.noise_growth() == &c.noise_growth
            };
            let prior = match shared.get(c.source.as_str()) {
                Some(prior) if same(prior.source()) => prior.clone(),
                _ => {
                    let model = Arc::new(
                        source_data
                            .to_model(c.hyperparameters.clone(), c.noise_variance, c.normalization)?
                            .with_noise_growth(c.noise_growth.clone()),
                    );
                    let prior = TransferPrior::with_points(model, target.x(), &points)?;
                    shared.insert(&c.source, prior.clone());
                    prior
                }
            };
            priors.push(prior);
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
        )?
        .with_grown_noise(GrownNoiseWeight::new(self.grown_noise_weight)?)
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
    /// Log marginal likelihood at these hyperparameters (normalised units);
    /// the VFE bound of a sparse GP.
    pub log_marginal_likelihood: f64,
    /// How its noise grows with the inputs (method.md §10.2); absent in a
    /// fit from before travd estimated it, which is then fitted again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_growth: Option<NoiseGrowth>,
    /// The training set (anchors marked), or a sparse GP's summary.
    #[serde(flatten)]
    pub data: GpDataExport,
}

/// What a [`GpExport`] is conditioned on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GpDataExport {
    /// The training set of an exact GP.
    Data(DataExport),
    /// A sparse GP's basis and summary.
    Sparse(SparseExport),
}

impl GpExport {
    /// Exports a conditioned GP.
    pub fn of(model: &GpModel) -> Self {
        let data = match SourceDataExport::of(model) {
            SourceDataExport::Exact(d) => GpDataExport::Data(d),
            SourceDataExport::Sparse(s) => GpDataExport::Sparse(s),
        };
        Self {
            hyperparameters: model.kernel().clone(),
            noise_variance: model.noise_variance(),
            normalization: model.normalization(),
            log_marginal_likelihood: model.log_marginal_likelihood(),
            noise_growth: Some(model.noise_growth().clone()),
            data,
        }
    }

    /// Conditions the GP again on the exported data (eq. 5, or §9 for a
    /// sparse GP); the result predicts exactly as the exported model did.
    pub fn to_model(&self) -> Result<GpModel> {
        let (kernel, noise, norm) = (
            self.hyperparameters.clone(),
            self.noise_variance,
            self.normalization,
        );
        let model = match &self.data {
            GpDataExport::Data(d) => GpModel::new(d.to_dataset()?, kernel, noise, norm),
            GpDataExport::Sparse(s) => s.to_model(kernel, noise, norm),
        }?;
        Ok(model.with_noise_growth(self.noise_growth.clone().unwrap_or_default()))
    }
}

//! A learned model as the API shows it: the mixture's settings and
//! components, and on request the training data it was conditioned on.
//! Made from the engine's export field for field, so that neither the
//! engine's nor the store's shape is the API's.

use std::collections::BTreeMap;

use serde::Serialize;
use travd_engine::KernelKind;
use travd_engine::base::support::InputBox;
use travd_engine::export::{
    ComponentExport, DataExport, ModelExport, SourceDataExport, SparseExport,
};

use super::prediction_views::{Kernel, Normalization};

/// A learned MS-TGPR model: everything needed to recompute its
/// predictions, with its training data when asked.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelDetail {
    /// Traversability index, e.g. `slip`.
    pub index: String,
    /// Kernel family of the components.
    pub kernel: KernelFamily,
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
    pub search: SearchView,
    /// One per (source, lambda).
    pub components: Vec<ComponentView>,
    /// The weight of the components with lambda below `lambda_threshold`
    /// (method.md §10.1).
    pub dissimilar_weight: f64,
    /// The weight on target noise that grows beyond the target's samples
    /// (method.md §10.2).
    pub grown_noise_weight: f64,
    /// Number of target training samples.
    pub n_target: usize,
    /// The training sets, when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub training_data: Option<TrainingDataView>,
}

/// A kernel family by its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum KernelFamily {
    /// eq. 3.
    SquaredExponential,
    /// eq. 4.
    Linear,
    /// eq. 4 plus eq. 3.
    LinearSe,
}

impl KernelFamily {
    /// The name gRPC and the export use.
    pub fn name(self) -> &'static str {
        match self {
            Self::SquaredExponential => "squared_exponential",
            Self::Linear => "linear",
            Self::LinearSe => "linear_se",
        }
    }
}

/// How the model was searched for.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SearchView {
    /// Random lambda vectors tried.
    pub lambda_candidates: usize,
    /// sigma_T values tried (physical).
    pub sigma_grid: Vec<f64>,
    /// CV folds.
    pub folds: usize,
    /// Target samples when sigma_T was last searched over the whole grid:
    /// `n_target` when this model's search was, fewer when it searched
    /// around the previous model's sigma_T as its samples grew.
    pub full_search_samples: usize,
}

/// One source component.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ComponentView {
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
    #[serde(skip_serializing_if = "no_growth")]
    pub noise_growth: Vec<f64>,
}

/// The training sets a model was conditioned on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainingDataView {
    /// Per source, its reference GPR's training set, or its sparse summary.
    pub sources: BTreeMap<String, SourceDataView>,
    /// The target training set.
    pub target: DataView,
}

/// A source's training data: its samples, or a sparse source's summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum SourceDataView {
    /// A sparse source's basis and summary (method.md §9).
    Sparse(SparseView),
    /// An exact source's training set.
    Exact(DataView),
}

/// A training set; `anchor` marks artificial samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DataView {
    /// Inputs, one row per sample.
    pub x: Vec<Vec<f64>>,
    /// Outputs (physical units).
    pub y: Vec<f64>,
    /// Which samples are artificial anchors.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub anchor: Vec<bool>,
}

/// What a sparse source is conditioned on (method.md §9), in normalised
/// output units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SparseView {
    /// Inducing inputs, one row each; empty for the linear kernel's exact
    /// weight-space basis.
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
    /// The box of the summarised measured inputs (method.md §12).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub support: Option<InputBoxView>,
}

/// The per-feature range of a GP's measured inputs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InputBoxView {
    /// Smallest measured value of each feature.
    pub lower: Vec<f64>,
    /// Largest measured value of each feature.
    pub upper: Vec<f64>,
}

impl ModelDetail {
    /// The view of `export`, with its training data only when `with_data`
    /// (the data is not copied otherwise).
    pub fn of(export: &ModelExport, with_data: bool) -> Self {
        Self {
            index: export.index.clone(),
            kernel: export.kernel.into(),
            features: export.features.clone(),
            method: export.method.clone(),
            sigma_t: export.sigma_t,
            lambda_threshold: export.lambda_threshold,
            objective: export.objective,
            seed: export.seed,
            search: SearchView {
                lambda_candidates: export.search.lambda_candidates,
                sigma_grid: export.search.sigma_grid.clone(),
                folds: export.search.folds,
                full_search_samples: export.search.full_search_samples,
            },
            components: export.components.iter().map(ComponentView::from).collect(),
            dissimilar_weight: export.dissimilar_weight,
            grown_noise_weight: export.grown_noise_weight,
            n_target: export.n_target,
            training_data: export
                .training_data
                .as_ref()
                .filter(|_| with_data)
                .map(|t| TrainingDataView {
                    sources: t
                        .sources
                        .iter()
                        .map(|(name, data)| (name.clone(), data.into()))
                        .collect(),
                    target: (&t.target).into(),
                }),
        }
    }
}

impl From<KernelKind> for KernelFamily {
    fn from(k: KernelKind) -> Self {
        match k {
            KernelKind::SquaredExponential => Self::SquaredExponential,
            KernelKind::Linear => Self::Linear,
            KernelKind::LinearSe => Self::LinearSe,
        }
    }
}

impl From<&ComponentExport> for ComponentView {
    fn from(c: &ComponentExport) -> Self {
        Self {
            source: c.source.clone(),
            lambda: c.lambda,
            weight: c.weight,
            normalization: c.normalization.into(),
            hyperparameters: (&c.hyperparameters).into(),
            noise_variance: c.noise_variance,
            noise_growth: c.noise_growth.rates().to_vec(),
        }
    }
}

impl From<&SourceDataExport> for SourceDataView {
    fn from(d: &SourceDataExport) -> Self {
        match d {
            SourceDataExport::Sparse(s) => Self::Sparse(s.into()),
            SourceDataExport::Exact(d) => Self::Exact(d.into()),
        }
    }
}

impl From<&DataExport> for DataView {
    fn from(d: &DataExport) -> Self {
        Self {
            x: d.x.clone(),
            y: d.y.clone(),
            anchor: d.anchor.clone(),
        }
    }
}

impl From<DataExport> for DataView {
    fn from(d: DataExport) -> Self {
        Self {
            x: d.x,
            y: d.y,
            anchor: d.anchor,
        }
    }
}

impl From<&SparseExport> for SparseView {
    fn from(s: &SparseExport) -> Self {
        Self {
            inducing: s.inducing.clone(),
            jitter: s.jitter,
            n: s.n,
            phi: s.phi.clone(),
            b: s.b.clone(),
            yty: s.yty,
            trace_kff: s.trace_kff,
            support: s.support.as_ref().map(InputBoxView::from),
        }
    }
}

impl From<&InputBox> for InputBoxView {
    fn from(b: &InputBox) -> Self {
        Self {
            lower: b.lower.clone(),
            upper: b.upper.clone(),
        }
    }
}

/// Whether rates of noise growth are no growth at all (every rate 0), which
/// is written as nothing.
fn no_growth(rates: &[f64]) -> bool {
    rates.iter().all(|b| *b == 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use travd_engine::Kernel as EngineKernel;
    use travd_engine::export::{SearchExport, TrainingDataExport};
    use travd_engine::gp::noise_growth::NoiseGrowth;

    fn export() -> ModelExport {
        let component = |source: &str, kind, growth: Vec<f64>| ComponentExport {
            source: source.into(),
            lambda: 0.9,
            weight: 0.5,
            normalization: travd_engine::Normalization {
                mean: 0.1,
                std: 0.2,
            },
            hyperparameters: EngineKernel::from_log_params(kind, 1, &[0.1, 0.2, 0.3, 0.4]),
            noise_variance: 0.01,
            noise_growth: NoiseGrowth::from_rates(growth),
        };
        let data = DataExport {
            x: vec![vec![1.0], vec![2.0]],
            y: vec![0.1, 0.2],
            anchor: vec![false, true],
        };
        let sparse = SparseExport {
            inducing: vec![vec![1.5]],
            jitter: 1e-8,
            n: 900,
            phi: vec![vec![3.0]],
            b: vec![0.5],
            yty: 12.0,
            trace_kff: 900.0,
            support: Some(InputBox {
                lower: vec![0.0],
                upper: vec![20.0],
            }),
        };
        ModelExport {
            index: "slip".into(),
            kernel: KernelKind::SquaredExponential,
            features: vec!["pitch_deg".into()],
            method: "marginal_open".into(),
            sigma_t: 0.05,
            lambda_threshold: 0.8,
            objective: -3.5,
            seed: 7,
            search: SearchExport {
                lambda_candidates: 200,
                sigma_grid: vec![0.01, 0.1],
                folds: 5,
                full_search_samples: 12,
            },
            components: vec![
                component("sand", KernelKind::SquaredExponential, vec![0.05]),
                component("gravel", KernelKind::LinearSe, vec![0.0]),
            ],
            dissimilar_weight: 0.1,
            grown_noise_weight: 0.3,
            n_target: 2,
            training_data: Some(TrainingDataExport {
                sources: BTreeMap::from([
                    ("gravel".to_string(), SourceDataExport::Sparse(sparse)),
                    ("sand".to_string(), SourceDataExport::Exact(data.clone())),
                ]),
                target: data,
            }),
        }
    }

    #[test]
    fn a_model_shows_as_the_engine_exports_it_with_or_without_its_data() {
        let export = export();
        assert_eq!(
            serde_json::to_value(ModelDetail::of(&export, true)).expect("serialises"),
            serde_json::to_value(&export).expect("serialises")
        );
        let without = ModelExport {
            training_data: None,
            ..export.clone()
        };
        assert_eq!(
            serde_json::to_value(ModelDetail::of(&export, false)).expect("serialises"),
            serde_json::to_value(&without).expect("serialises")
        );
    }

    #[test]
    fn kernel_families_are_named_as_the_engine_names_them() {
        for kind in [
            KernelKind::SquaredExponential,
            KernelKind::Linear,
            KernelKind::LinearSe,
        ] {
            let family = KernelFamily::from(kind);
            assert_eq!(family.name(), kind.name());
            assert_eq!(
                serde_json::to_value(family).expect("serialises"),
                serde_json::to_value(kind).expect("serialises")
            );
        }
    }
}

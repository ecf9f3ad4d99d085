//! The stored shape of learned models: a mission's MS-TGPR model and a
//! domain's reference GPR, each with the data that rebuilds it exactly.
//! These are the on-disk format; the engine's export types convert to and
//! from them, so an engine change never silently changes what is on disk.
//! Fields added after the first schema read as their older meaning when
//! absent (`serde(default)`); the tests read every older shape.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use travd_engine::base::support::InputBox;
use travd_engine::export::{
    ComponentExport, DataExport, GpDataExport, GpExport, ModelExport, SearchExport,
    SourceDataExport, SparseExport, TrainingDataExport,
};
use travd_engine::gp::noise_growth::NoiseGrowth;
use travd_engine::kernels::linear::Linear;
use travd_engine::kernels::linear_se::LinearSe;
use travd_engine::kernels::squared_exponential::SquaredExponential;
use travd_engine::{Kernel, KernelKind, Normalization};

/// A mission's learned model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct ModelRecord {
    index: String,
    kernel: KernelFamilyRecord,
    features: Vec<String>,
    method: String,
    sigma_t: f64,
    lambda_threshold: f64,
    objective: f64,
    seed: u64,
    search: SearchRecord,
    components: Vec<ComponentRecord>,
    /// Records from before it are of guarded methods: 0.
    #[serde(default)]
    dissimilar_weight: f64,
    /// Records from before it were learned without grown noise: 0.
    #[serde(default)]
    grown_noise_weight: f64,
    n_target: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    training_data: Option<TrainingDataRecord>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum KernelFamilyRecord {
    SquaredExponential,
    Linear,
    LinearSe,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SearchRecord {
    lambda_candidates: usize,
    sigma_grid: Vec<f64>,
    folds: usize,
    /// 0 in a record written before it was kept: the next retrain then
    /// searches the whole grid.
    #[serde(default)]
    full_search_samples: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct ComponentRecord {
    source: String,
    lambda: f64,
    weight: f64,
    normalization: NormalizationRecord,
    hyperparameters: KernelRecord,
    noise_variance: f64,
    /// Records from before noise growth have none: the same noise everywhere.
    #[serde(default, skip_serializing_if = "no_growth")]
    noise_growth: Vec<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct NormalizationRecord {
    mean: f64,
    std: f64,
}

/// Each family refuses the others' fields, so exactly one reads a record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
enum KernelRecord {
    LinearSe(LinearSeRecord),
    SquaredExponential(SeRecord),
    Linear(LinearRecord),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SeRecord {
    a1: f64,
    a2: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LinearRecord {
    a3: f64,
    a4: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LinearSeRecord {
    a3: f64,
    a4: f64,
    a1: f64,
    a2: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct TrainingDataRecord {
    sources: BTreeMap<String, SourceDataRecord>,
    target: DataRecord,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
enum SourceDataRecord {
    Sparse(SparseRecord),
    Exact(DataRecord),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct DataRecord {
    x: Vec<Vec<f64>>,
    y: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    anchor: Vec<bool>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SparseRecord {
    inducing: Vec<Vec<f64>>,
    jitter: f64,
    n: usize,
    phi: Vec<Vec<f64>>,
    b: Vec<f64>,
    yty: f64,
    trace_kff: f64,
    /// Records from before support was kept cover nothing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    support: Option<InputBoxRecord>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct InputBoxRecord {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

/// A domain's reference GPR.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct GpRecord {
    hyperparameters: KernelRecord,
    noise_variance: f64,
    normalization: NormalizationRecord,
    log_marginal_likelihood: f64,
    /// Absent in fits from before noise growth, which are then refitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    noise_growth: Option<Vec<f64>>,
    #[serde(flatten)]
    data: GpDataRecord,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum GpDataRecord {
    Data(DataRecord),
    Sparse(SparseRecord),
}

impl From<&ModelExport> for ModelRecord {
    fn from(e: &ModelExport) -> Self {
        Self {
            index: e.index.clone(),
            kernel: e.kernel.into(),
            features: e.features.clone(),
            method: e.method.clone(),
            sigma_t: e.sigma_t,
            lambda_threshold: e.lambda_threshold,
            objective: e.objective,
            seed: e.seed,
            search: SearchRecord {
                lambda_candidates: e.search.lambda_candidates,
                sigma_grid: e.search.sigma_grid.clone(),
                folds: e.search.folds,
                full_search_samples: e.search.full_search_samples,
            },
            components: e.components.iter().map(Into::into).collect(),
            dissimilar_weight: e.dissimilar_weight,
            grown_noise_weight: e.grown_noise_weight,
            n_target: e.n_target,
            training_data: e.training_data.as_ref().map(|t| TrainingDataRecord {
                sources: t
                    .sources
                    .iter()
                    .map(|(name, d)| (name.clone(), d.into()))
                    .collect(),
                target: (&t.target).into(),
            }),
        }
    }
}

impl From<ModelRecord> for ModelExport {
    fn from(r: ModelRecord) -> Self {
        Self {
            index: r.index,
            kernel: r.kernel.into(),
            features: r.features,
            method: r.method,
            sigma_t: r.sigma_t,
            lambda_threshold: r.lambda_threshold,
            objective: r.objective,
            seed: r.seed,
            search: SearchExport {
                lambda_candidates: r.search.lambda_candidates,
                sigma_grid: r.search.sigma_grid,
                folds: r.search.folds,
                full_search_samples: r.search.full_search_samples,
            },
            components: r.components.into_iter().map(Into::into).collect(),
            dissimilar_weight: r.dissimilar_weight,
            grown_noise_weight: r.grown_noise_weight,
            n_target: r.n_target,
            training_data: r.training_data.map(|t| TrainingDataExport {
                sources: t
                    .sources
                    .into_iter()
                    .map(|(name, d)| (name, d.into()))
                    .collect(),
                target: t.target.into(),
            }),
        }
    }
}

impl From<&GpExport> for GpRecord {
    fn from(e: &GpExport) -> Self {
        Self {
            hyperparameters: (&e.hyperparameters).into(),
            noise_variance: e.noise_variance,
            normalization: e.normalization.into(),
            log_marginal_likelihood: e.log_marginal_likelihood,
            noise_growth: e.noise_growth.as_ref().map(|g| g.rates().to_vec()),
            data: match &e.data {
                GpDataExport::Data(d) => GpDataRecord::Data(d.into()),
                GpDataExport::Sparse(s) => GpDataRecord::Sparse(s.into()),
            },
        }
    }
}

impl From<GpRecord> for GpExport {
    fn from(r: GpRecord) -> Self {
        Self {
            hyperparameters: r.hyperparameters.into(),
            noise_variance: r.noise_variance,
            normalization: r.normalization.into(),
            log_marginal_likelihood: r.log_marginal_likelihood,
            noise_growth: r.noise_growth.map(NoiseGrowth::from_rates),
            data: match r.data {
                GpDataRecord::Data(d) => GpDataExport::Data(d.into()),
                GpDataRecord::Sparse(s) => GpDataExport::Sparse(s.into()),
            },
        }
    }
}

impl From<KernelKind> for KernelFamilyRecord {
    fn from(k: KernelKind) -> Self {
        match k {
            KernelKind::SquaredExponential => Self::SquaredExponential,
            KernelKind::Linear => Self::Linear,
            KernelKind::LinearSe => Self::LinearSe,
        }
    }
}

impl From<KernelFamilyRecord> for KernelKind {
    fn from(k: KernelFamilyRecord) -> Self {
        match k {
            KernelFamilyRecord::SquaredExponential => Self::SquaredExponential,
            KernelFamilyRecord::Linear => Self::Linear,
            KernelFamilyRecord::LinearSe => Self::LinearSe,
        }
    }
}

impl From<&ComponentExport> for ComponentRecord {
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

impl From<ComponentRecord> for ComponentExport {
    fn from(c: ComponentRecord) -> Self {
        Self {
            source: c.source,
            lambda: c.lambda,
            weight: c.weight,
            normalization: c.normalization.into(),
            hyperparameters: c.hyperparameters.into(),
            noise_variance: c.noise_variance,
            noise_growth: NoiseGrowth::from_rates(c.noise_growth),
        }
    }
}

impl From<Normalization> for NormalizationRecord {
    fn from(n: Normalization) -> Self {
        Self {
            mean: n.mean,
            std: n.std,
        }
    }
}

impl From<NormalizationRecord> for Normalization {
    fn from(n: NormalizationRecord) -> Self {
        Self {
            mean: n.mean,
            std: n.std,
        }
    }
}

impl From<&Kernel> for KernelRecord {
    fn from(k: &Kernel) -> Self {
        match k {
            Kernel::LinearSe(k) => Self::LinearSe(LinearSeRecord {
                a3: k.a3,
                a4: k.a4,
                a1: k.a1,
                a2: k.a2.clone(),
            }),
            Kernel::SquaredExponential(k) => Self::SquaredExponential(SeRecord {
                a1: k.a1,
                a2: k.a2.clone(),
            }),
            Kernel::Linear(k) => Self::Linear(LinearRecord { a3: k.a3, a4: k.a4 }),
        }
    }
}

impl From<KernelRecord> for Kernel {
    fn from(k: KernelRecord) -> Self {
        match k {
            KernelRecord::LinearSe(k) => Self::LinearSe(LinearSe {
                a3: k.a3,
                a4: k.a4,
                a1: k.a1,
                a2: k.a2,
            }),
            KernelRecord::SquaredExponential(k) => {
                Self::SquaredExponential(SquaredExponential { a1: k.a1, a2: k.a2 })
            }
            KernelRecord::Linear(k) => Self::Linear(Linear { a3: k.a3, a4: k.a4 }),
        }
    }
}

impl From<&SourceDataExport> for SourceDataRecord {
    fn from(d: &SourceDataExport) -> Self {
        match d {
            SourceDataExport::Sparse(s) => Self::Sparse(s.into()),
            SourceDataExport::Exact(d) => Self::Exact(d.into()),
        }
    }
}

impl From<SourceDataRecord> for SourceDataExport {
    fn from(d: SourceDataRecord) -> Self {
        match d {
            SourceDataRecord::Sparse(s) => Self::Sparse(s.into()),
            SourceDataRecord::Exact(d) => Self::Exact(d.into()),
        }
    }
}

impl From<&DataExport> for DataRecord {
    fn from(d: &DataExport) -> Self {
        Self {
            x: d.x.clone(),
            y: d.y.clone(),
            anchor: d.anchor.clone(),
        }
    }
}

impl From<DataRecord> for DataExport {
    fn from(d: DataRecord) -> Self {
        Self {
            x: d.x,
            y: d.y,
            anchor: d.anchor,
        }
    }
}

impl From<&SparseExport> for SparseRecord {
    fn from(s: &SparseExport) -> Self {
        Self {
            inducing: s.inducing.clone(),
            jitter: s.jitter,
            n: s.n,
            phi: s.phi.clone(),
            b: s.b.clone(),
            yty: s.yty,
            trace_kff: s.trace_kff,
            support: s.support.as_ref().map(|b| InputBoxRecord {
                lower: b.lower.clone(),
                upper: b.upper.clone(),
            }),
        }
    }
}

impl From<SparseRecord> for SparseExport {
    fn from(s: SparseRecord) -> Self {
        Self {
            inducing: s.inducing,
            jitter: s.jitter,
            n: s.n,
            phi: s.phi,
            b: s.b,
            yty: s.yty,
            trace_kff: s.trace_kff,
            support: s.support.map(|b| InputBox {
                lower: b.lower,
                upper: b.upper,
            }),
        }
    }
}

/// Whether rates of noise growth are no growth at all (every rate 0), which
/// is written as nothing.
fn no_growth(rates: &[f64]) -> bool {
    rates.iter().all(|b| *b == 0.0)
}

#[cfg(test)]
#[path = "model_records_tests.rs"]
mod tests;

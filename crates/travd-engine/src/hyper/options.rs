//! How hard to search for a GP's hyperparameters, exactly or sparse, and
//! where the search starts (method.md §2, §9.3).

use serde::{Deserialize, Serialize};

use crate::base::data::Dataset;
use crate::base::optimize::Bounds;
use crate::base::parallel::default_threads;
use crate::base::rng::SeededRng;
use crate::kernels::kernel::KernelKind;

/// How hard to search for the hyperparameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitOptions {
    /// Random restarts in addition to the data-informed start (sklearn's
    /// `n_restarts_optimizer`).
    pub restarts: usize,
    /// Seed of the restarts.
    pub seed: u64,
    /// Iterations every start runs before the screening.
    pub screening_iterations: usize,
    /// Starts that survive the screening and run to convergence.
    pub survivors: usize,
    /// Worker threads for the restarts (results do not depend on it).
    pub threads: usize,
    /// When a training set is large enough to be fitted sparse (§9).
    #[serde(default)]
    pub sparse: SparseOptions,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            restarts: 10,
            seed: 0,
            screening_iterations: 6,
            survivors: 3,
            threads: default_threads(),
            sparse: SparseOptions::default(),
        }
    }
}

/// What the fit reached and how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Log marginal likelihood of the normalised outputs at the optimum.
    pub log_marginal_likelihood: f64,
    /// Starts tried (1 + restarts).
    pub starts: usize,
    /// Seed used.
    pub seed: u64,
    /// Objective evaluations over all starts.
    pub evaluations: usize,
    /// Jitter the final factorisation needed (0 if none).
    pub jitter: f64,
    /// Basis functions of a sparse fit (inducing inputs, or the linear
    /// kernel's weights); absent for an exact fit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub basis_size: Option<usize>,
}

/// When and how a source becomes sparse. Defaults chosen by `benches/scale.rs`
/// (docs/large-sources.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SparseOptions {
    /// Training sets larger than this are fitted sparse.
    pub threshold: usize,
    /// Inducing inputs m (squared-exponential kernel).
    pub inducing: usize,
    /// The restarts are screened on an evenly strided subsample of at most
    /// this many samples; only the best is refined on the full data.
    pub screening_samples: usize,
    /// Most L-BFGS iterations of the refinement on the full data.
    pub refine_iterations: usize,
}

/// Training sets above this many samples are fitted sparse by default.
pub const DEFAULT_SPARSE_THRESHOLD: usize = 500;
/// Inducing inputs of a sparse squared-exponential source by default.
pub const DEFAULT_INDUCING: usize = 128;
/// Most inducing inputs of `linear_se`'s departure from its line (§9.1):
/// a bend on top of an exact line needs few. On 100,000 samples of a line
/// the bound with 32 was within 0.002 of 128's (100511.592 against
/// 100511.593) and the fit took a quarter of the time (3.5 s against
/// 15 s, debug build), which a shared library's service waits on.
pub const DEPARTURE_INDUCING: usize = 32;

impl Default for SparseOptions {
    fn default() -> Self {
        Self {
            threshold: DEFAULT_SPARSE_THRESHOLD,
            inducing: DEFAULT_INDUCING,
            screening_samples: 2048,
            refine_iterations: 60,
        }
    }
}

/// Bounds in log space; at least as wide as scikit-learn's defaults
/// (1e-5..1e5 for every hyperparameter) so we can never do worse than it
/// for lack of room.
pub(crate) fn log_bounds(kind: KernelKind, data: &Dataset) -> Bounds {
    let noise = (1e-6f64.ln(), 1e5f64.ln());
    // a2 = 1 / (2 l^2) with l in [1e-5, 1e5]
    let se = |lo: &mut Vec<f64>, hi: &mut Vec<f64>| {
        lo.push(1e-5f64.ln());
        hi.push(1e5f64.ln());
        for _ in 0..data.dim() {
            lo.push((0.5 / 1e10f64).ln());
            hi.push((0.5 / 1e-10f64).ln());
        }
    };
    let (mut lo, mut hi) = (Vec::new(), Vec::new());
    if matches!(kind, KernelKind::Linear | KernelKind::LinearSe) {
        lo.extend([1e-8f64.ln(), 1e-10f64.ln()]);
        hi.extend([1e5f64.ln(), 1e5f64.ln()]);
    }
    if matches!(kind, KernelKind::SquaredExponential | KernelKind::LinearSe) {
        se(&mut lo, &mut hi);
    }
    lo.push(noise.0);
    hi.push(noise.1);
    Bounds { lo, hi }
}

/// A data-informed first start, then seeded random ones spread around it.
pub(crate) fn starting_points(
    kind: KernelKind,
    data: &Dataset,
    options: &FitOptions,
) -> Vec<Vec<f64>> {
    let mut rng = SeededRng::new(options.seed);
    let d = data.dim();
    let ranges: Vec<f64> = (0..d)
        .map(|j| {
            let col = data.x().col(j);
            let (lo, hi) = col
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                    (a.min(v), b.max(v))
                });
            if hi > lo { hi - lo } else { 1.0 }
        })
        .collect();
    let mean_sq: f64 = (0..data.len())
        .map(|i| data.row(i).iter().map(|v| v * v).sum::<f64>())
        .sum::<f64>()
        / data.len() as f64;
    let mean_sq = if mean_sq > 0.0 { mean_sq } else { 1.0 };
    let mut starts = Vec::with_capacity(options.restarts + 1);
    for s in 0..=options.restarts {
        let first = s == 0;
        let mut p = Vec::new();
        if matches!(kind, KernelKind::Linear | KernelKind::LinearSe) {
            let a4 = 1.0 / mean_sq;
            p.push(if first {
                0.0
            } else {
                rng.uniform_in(0.01f64.ln(), 100f64.ln())
            });
            p.push(if first {
                a4.ln()
            } else {
                a4.ln() + rng.uniform_in(-4.6, 4.6)
            });
        }
        match kind {
            KernelKind::SquaredExponential => {
                p.push(if first {
                    0.0
                } else {
                    rng.uniform_in(0.1f64.ln(), 10f64.ln())
                });
                for r in &ranges {
                    let l = if first {
                        0.5 * r
                    } else {
                        (rng.uniform_in((r / 30.0).ln(), (3.0 * r).ln())).exp()
                    };
                    p.push((0.5 / (l * l)).ln());
                }
            }
            // The departure from the line: smaller than the line's share of
            // the variance, and on shorter scales than the data's range.
            KernelKind::LinearSe => {
                p.push(if first {
                    0.1f64.ln()
                } else {
                    rng.uniform_in(0.01f64.ln(), 0.0)
                });
                for r in &ranges {
                    let l = if first {
                        0.25 * r
                    } else {
                        (rng.uniform_in((r / 30.0).ln(), r.ln())).exp()
                    };
                    p.push((0.5 / (l * l)).ln());
                }
            }
            KernelKind::Linear => {}
        }
        p.push(if first {
            0.1f64.ln()
        } else {
            rng.uniform_in(1e-4f64.ln(), 0.0)
        });
        starts.push(p);
    }
    starts
}

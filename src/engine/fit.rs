//! Fitting a GP's hyperparameters by maximising the log marginal likelihood
//! (method.md §2): analytic gradients, seeded restarts screened after a few
//! iterations so only promising ones are run to convergence, and the
//! restarts spread over the machine's cores.

use serde::{Deserialize, Serialize};

use super::data::{Dataset, Normalization};
use super::error::{EngineError, Result};
use super::gpr::{GpModel, lml_with_gradient};
use super::kernel::{Kernel, KernelKind};
use super::noise_growth::NoiseGrowth;
use super::optimize::{Bounds, MinimizerState, Tolerances};
use super::rng::SeededRng;
use super::sparse_fit::{SparseOptions, fit_sparse};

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

/// Fits `kind`'s hyperparameters and noise on `data` and returns the
/// conditioned model with a report of the search: exactly up to
/// `options.sparse.threshold` samples, sparse (§9) above.
pub fn fit_gpr(
    data: Dataset,
    kind: KernelKind,
    options: &FitOptions,
) -> Result<(GpModel, FitReport)> {
    let (x, y) = (data.x().to_owned(), data.y().to_vec());
    let (model, report) = if data.len() > options.sparse.threshold {
        fit_sparse(&data, kind, options)?
    } else {
        fit_exact(data, kind, options)?
    };
    // How its noise grows with the inputs (method.md §10.2), for the
    // targets it is a source to.
    let growth = NoiseGrowth::of_model(&model, x.as_ref(), &y);
    Ok((model.with_noise_growth(growth), report))
}

/// [`fit_gpr`] on the exact path.
fn fit_exact(
    data: Dataset,
    kind: KernelKind,
    options: &FitOptions,
) -> Result<(GpModel, FitReport)> {
    let normalization = Normalization::of(data.y(), "training outputs")?;
    let y: Vec<f64> = data.y().iter().map(|&v| normalization.forward(v)).collect();
    let x = data.x();
    let bounds = log_bounds(kind, &data);
    let starts = starting_points(kind, &data, options);
    let objective = |p: &[f64]| {
        lml_with_gradient(kind, x, &y, p)
            .ok()
            .map(|(f, g)| (-f, g.into_iter().map(|v| -v).collect::<Vec<f64>>()))
    };
    let tol = Tolerances::default();
    let threads = options.threads.max(1);

    let run =
        |work: Vec<(usize, Vec<f64>)>, iterations: usize, from: Vec<Option<MinimizerState>>| {
            parallel_map(
                work.into_iter().zip(from).collect(),
                threads,
                |((_, x0), prior)| {
                    let mut state = match prior {
                        Some(s) => s,
                        None => MinimizerState::start(&objective, &bounds, x0)?,
                    };
                    state.advance(&objective, &bounds, &tol, iterations);
                    Some(state)
                },
            )
        };
    let indexed: Vec<(usize, Vec<f64>)> = starts.into_iter().enumerate().collect();
    let n_starts = indexed.len();
    let screened = run(
        indexed.clone(),
        options.screening_iterations,
        vec![None; n_starts],
    );
    let mut ranked: Vec<(usize, MinimizerState)> = screened
        .into_iter()
        .enumerate()
        .filter_map(|(i, s)| s.map(|s| (i, s)))
        .collect();
    if ranked.is_empty() {
        return Err(EngineError::Optimisation {
            reason: "the log marginal likelihood could not be evaluated at any start".into(),
        });
    }
    ranked.sort_by(|a, b| a.1.f.total_cmp(&b.1.f).then(a.0.cmp(&b.0)));
    ranked.truncate(options.survivors.max(1));
    let work: Vec<(usize, Vec<f64>)> = ranked.iter().map(|(i, s)| (*i, s.x.clone())).collect();
    let prior: Vec<Option<MinimizerState>> = ranked.into_iter().map(|(_, s)| Some(s)).collect();
    let finished = run(work, tol.max_iterations, prior);
    let mut evaluations = 0;
    let mut best: Option<MinimizerState> = None;
    for s in finished.into_iter().flatten() {
        evaluations += s.evaluations;
        if best.as_ref().is_none_or(|b| s.f < b.f) {
            best = Some(s);
        }
    }
    let best = best.ok_or_else(|| EngineError::Optimisation {
        reason: "every surviving start failed".into(),
    })?;
    let d = data.dim();
    let np = kind.n_params(d);
    let kernel = Kernel::from_log_params(kind, d, &best.x[..np]);
    let noise = best.x[np].exp();
    let model = GpModel::new(data, kernel, noise, normalization)?;
    let report = FitReport {
        log_marginal_likelihood: model.log_marginal_likelihood(),
        starts: n_starts,
        seed: options.seed,
        evaluations,
        jitter: model.jitter(),
        basis_size: None,
    };
    Ok((model, report))
}

thread_local! {
    /// This thread's share of the cores, when it has been given one.
    static THREAD_BUDGET: std::cell::Cell<Option<usize>> = const { std::cell::Cell::new(None) };
}

/// The cores this process may use, read once: the standard library reads
/// the cgroup's quota from files on every call, which a query path cannot
/// afford.
pub fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Worker threads to use by default: this thread's budget if it has one
/// ([`set_thread_budget`]), else the machine's cores, at most four.
pub fn default_threads() -> usize {
    THREAD_BUDGET
        .with(|b| b.get())
        .unwrap_or_else(|| cores().min(4))
}

/// Bounds the threads this thread's engine calls use (at least one): a
/// training thread gets its share of the training budget, so jobs running
/// side by side never start more threads than the budget.
pub fn set_thread_budget(threads: usize) {
    THREAD_BUDGET.with(|b| b.set(Some(threads.max(1))));
}

/// Runs `f` over `items` on up to `threads` scoped threads, keeping order.
/// Each thread takes the next item when it is free, so items of unequal
/// cost (sources of different sizes, restarts that converge at different
/// speeds) keep every thread busy until the queue is empty.
pub fn parallel_map<T: Send, R: Send>(
    items: Vec<T>,
    threads: usize,
    f: impl Fn(T) -> R + Sync,
) -> Vec<R> {
    let n = items.len();
    let threads = threads.min(n);
    if threads <= 1 {
        return items.into_iter().map(f).collect();
    }
    let queue = std::sync::Mutex::new(items.into_iter().enumerate());
    let next = || {
        queue
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .next()
    };
    let (f, next) = (&f, &next);
    // Nested calls share this call's budget instead of multiplying it.
    let child_budget = (default_threads() / threads).max(1);
    let mut out: Vec<(usize, R)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(move || {
                    set_thread_budget(child_budget);
                    let mut done = Vec::new();
                    while let Some((i, t)) = next() {
                        done.push((i, f(t)));
                    }
                    done
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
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

#[cfg(test)]
mod tests {
    use super::*;

    fn noisy_sine(n: usize, seed: u64) -> Dataset {
        let mut rng = SeededRng::new(seed);
        let rows: Vec<Vec<f64>> = (0..n).map(|i| vec![30.0 * i as f64 / n as f64]).collect();
        let y: Vec<f64> = rows
            .iter()
            .map(|r| (r[0] / 5.0).sin() + 0.1 * rng.normal())
            .collect();
        Dataset::new(&rows, &y).unwrap()
    }

    #[test]
    fn fit_is_reproducible_and_independent_of_threads() {
        let data = noisy_sine(40, 3);
        let one = FitOptions {
            threads: 1,
            ..FitOptions::default()
        };
        let two = FitOptions {
            threads: 2,
            ..FitOptions::default()
        };
        let (a, ra) = fit_gpr(data.clone(), KernelKind::SquaredExponential, &one).unwrap();
        let (b, rb) = fit_gpr(data, KernelKind::SquaredExponential, &two).unwrap();
        assert_eq!(ra.log_marginal_likelihood, rb.log_marginal_likelihood);
        assert_eq!(a.kernel(), b.kernel());
        assert_eq!(ra.starts, 11);
    }

    #[test]
    fn fitted_optimum_has_zero_gradient_and_sane_noise() {
        let data = noisy_sine(60, 5);
        let (gp, _) =
            fit_gpr(data, KernelKind::SquaredExponential, &FitOptions::default()).unwrap();
        let mut p = crate::engine::kernel::CovarianceFunction::log_params(gp.kernel());
        p.push(gp.noise_variance().ln());
        let (_, g) = lml_with_gradient(
            KernelKind::SquaredExponential,
            gp.data().unwrap().x(),
            &gp.data()
                .unwrap()
                .y()
                .iter()
                .map(|&v| gp.normalization().forward(v))
                .collect::<Vec<_>>(),
            &p,
        )
        .unwrap();
        assert!(g.iter().all(|v| v.abs() < 1e-3), "{g:?}");
        // True noise sd 0.1 in physical units.
        let sd = (gp.noise_variance()).sqrt() * gp.normalization().std;
        assert!((0.06..0.16).contains(&sd), "noise sd {sd}");
    }
}

//! Fitting a GP's hyperparameters by maximising the log marginal likelihood
//! (method.md §2): analytic gradients, seeded restarts screened after a few
//! iterations so only promising ones are run to convergence, and the
//! restarts spread over the machine's cores.

use crate::base::data::{Dataset, Normalization};
use crate::base::error::{EngineError, Result};
use crate::base::optimize::{MinimizerState, Tolerances};
use crate::base::parallel::parallel_map;
use crate::gp::exact::{GpModel, lml_with_gradient};
use crate::hyper::options::{FitOptions, FitReport, log_bounds, starting_points};
use crate::hyper::sparse::fit_sparse;
use crate::kernels::kernel::{Kernel, KernelKind};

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
    let growth = model.residual_noise_growth(x.as_ref(), &y);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::rng::SeededRng;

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
        let mut p = crate::kernels::covariance::CovarianceFunction::log_params(gp.kernel());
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

//! Deterministic synthetic domains shared by the engine tests.

use std::sync::Arc;

use travd_engine::base::data::Dataset;
use travd_engine::base::data::Normalization;
use travd_engine::base::rng::SeededRng;
use travd_engine::gp::exact::GpModel;
use travd_engine::hyper::fit::fit_gpr;
use travd_engine::hyper::options::FitOptions;
use travd_engine::kernels::kernel::{Kernel, KernelKind};
use travd_engine::kernels::squared_exponential::SquaredExponential;
use travd_engine::learning::search::SourceModel;

/// A logistic slip-slope curve rising around `mid` degrees.
pub fn slip_curve(pitch: f64, mid: f64, width: f64) -> f64 {
    1.0 / (1.0 + (-(pitch - mid) / width).exp())
}

/// `n` noisy samples of a logistic curve on [lo, hi] degrees.
pub fn slip_domain(n: usize, lo: f64, hi: f64, mid: f64, noise: f64, seed: u64) -> Dataset {
    let mut rng = SeededRng::new(seed);
    let rows: Vec<Vec<f64>> = (0..n).map(|_| vec![rng.uniform_in(lo, hi)]).collect();
    let y: Vec<f64> = rows
        .iter()
        .map(|r| slip_curve(r[0], mid, 3.0) + noise * rng.normal())
        .collect();
    Dataset::new(&rows, &y).expect("valid synthetic data")
}

/// A source model with fixed, plausible hyperparameters (no fitting), so
/// identity tests do not depend on the optimiser.
pub fn fixed_source(n: usize, mid: f64, seed: u64) -> Arc<GpModel> {
    let data = slip_domain(n, 0.0, 28.0, mid, 0.05, seed);
    let norm = Normalization::of(data.y(), "source").expect("varied outputs");
    let kernel = Kernel::SquaredExponential(SquaredExponential {
        a1: 1.1,
        a2: vec![0.006],
    });
    Arc::new(GpModel::new(data, kernel, 0.02, norm).expect("conditions"))
}

/// A fitted source model.
pub fn fitted_source(name: &str, n: usize, mid: f64, seed: u64) -> SourceModel {
    let data = slip_domain(n, 0.0, 28.0, mid, 0.05, seed);
    let (model, _) = fit_gpr(
        data,
        KernelKind::SquaredExponential,
        &FitOptions {
            restarts: 3,
            ..Default::default()
        },
    )
    .expect("fits");
    SourceModel {
        name: name.to_string(),
        model: Arc::new(model),
    }
}

/// Relative error with a floor, for comparing computed quantities.
pub fn rel_err(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-3)
}

/// Asserts two slices agree to `tol` relative error.
pub fn assert_close(what: &str, a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            rel_err(*x, *y) <= tol,
            "{what}[{i}]: {x} vs {y} (rel {:e})",
            rel_err(*x, *y)
        );
    }
}

//! Bad input gives a typed error, never a NaN in an output.

use faer::Mat;
use travd_engine::base::data::Dataset;
use travd_engine::base::error::EngineError;
use travd_engine::hyper::fit::fit_gpr;
use travd_engine::hyper::options::FitOptions;
use travd_engine::kernels::kernel::KernelKind;
use travd_engine::learning::search::{LearningOptions, learn};
use travd_engine::mixture::mstgpr::softmax_weights;
use travd_engine::transfer::prior::TransferPrior;

use crate::helpers::{fitted_source, fixed_source, slip_domain};

#[test]
fn lambda_outside_unit_interval_is_refused() {
    let source = fixed_source(30, 15.0, 1);
    let target = slip_domain(8, 0.0, 5.0, 15.0, 0.05, 2);
    let prior = TransferPrior::new(source, target.x()).unwrap();
    for bad in [1.0001, -1.5, f64::NAN] {
        assert!(matches!(
            prior.condition(bad, 0.05, target.y()),
            Err(EngineError::LambdaOutOfRange { .. })
        ));
    }
    assert!(matches!(
        softmax_weights(&[0.5, 2.0], 0.0),
        Err(EngineError::LambdaOutOfRange { value: 2.0 })
    ));
    assert!(matches!(
        prior.condition(0.5, 0.0, target.y()),
        Err(EngineError::InvalidParameter { .. })
    ));
    assert!(matches!(
        prior.condition(0.5, 0.05, &[0.1]),
        Err(EngineError::DimensionMismatch { .. })
    ));
}

#[test]
fn no_source_above_threshold_is_explicit() {
    assert!(matches!(
        softmax_weights(&[0.2, 0.5], 0.8),
        Err(EngineError::NoSourceAboveThreshold { threshold, best_lambda }) if threshold == 0.8 && best_lambda == 0.5
    ));
    let sources = vec![fitted_source("a", 30, 12.0, 3)];
    let target = slip_domain(10, 0.0, 5.0, 12.0, 0.05, 4);
    let impossible = LearningOptions {
        lambda_threshold: 1.5,
        ..Default::default()
    };
    assert!(matches!(
        learn(&sources, &target, &impossible),
        Err(EngineError::NoSourceAboveThreshold { .. })
    ));
}

#[test]
fn degenerate_training_sets_are_refused() {
    let constant = Dataset::new(&[vec![1.0], vec![2.0], vec![3.0]], &[0.2, 0.2, 0.2]).unwrap();
    assert!(matches!(
        fit_gpr(
            constant,
            KernelKind::SquaredExponential,
            &FitOptions::default()
        ),
        Err(EngineError::ZeroVariance { .. })
    ));
    let sources = vec![fitted_source("a", 30, 12.0, 5)];
    let one = Dataset::new(&[vec![1.0]], &[0.1]).unwrap();
    assert!(matches!(
        learn(&sources, &one, &LearningOptions::default()),
        Err(EngineError::InvalidParameter { .. })
    ));
    let two_d = Dataset::new(&[vec![1.0, 0.0], vec![2.0, 1.0]], &[0.1, 0.2]).unwrap();
    assert!(matches!(
        learn(&sources, &two_d, &LearningOptions::default()),
        Err(EngineError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        learn(&[], &two_d, &LearningOptions::default()),
        Err(EngineError::Empty { .. })
    ));
}

#[test]
fn bad_query_points_are_refused() {
    let source = fixed_source(30, 15.0, 6);
    let target = slip_domain(8, 0.0, 5.0, 15.0, 0.05, 7);
    let prior = TransferPrior::new(source.clone(), target.x()).unwrap();
    let tgpr = prior.condition(0.5, 0.05, target.y()).unwrap();
    let nan = Mat::from_fn(2, 1, |i, _| if i == 1 { f64::NAN } else { 1.0 });
    assert!(matches!(
        tgpr.predict(nan.as_ref()),
        Err(EngineError::NonFinite { index: 1, .. })
    ));
    let wide = Mat::from_fn(2, 2, |_, _| 1.0);
    assert!(matches!(
        tgpr.predict(wide.as_ref()),
        Err(EngineError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        source.predict(Mat::<f64>::zeros(0, 1).as_ref()),
        Err(EngineError::Empty { .. })
    ));
}

#[test]
fn extreme_but_valid_inputs_give_finite_outputs() {
    // Far outside the data, with tiny noise: variances stay >= 0, no NaN.
    let source = fixed_source(50, 15.0, 8);
    let target = slip_domain(10, 0.0, 5.0, 15.0, 0.05, 9);
    let prior = TransferPrior::new(source, target.x()).unwrap();
    let tgpr = prior.condition(1.0, 1e-6, target.y()).unwrap();
    let x = Mat::from_fn(5, 1, |i, _| [-80.0, 0.0, 4.999, 45.0, 90.0][i]);
    let p = tgpr.predict(x.as_ref()).unwrap();
    assert!(
        p.mean
            .iter()
            .chain(&p.variance)
            .chain(&p.latent_variance)
            .all(|v| v.is_finite())
    );
    assert!(p.latent_variance.iter().all(|&v| v >= 0.0));
}

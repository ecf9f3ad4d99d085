//! Reference values from scikit-learn's GaussianProcessRegressor, generated
//! once by tests/fixtures/make_sklearn_reference.py and committed.

use serde::Deserialize;
use travd_engine::Dataset;
use travd_engine::base::data::Normalization;
use travd_engine::base::data::points;
use travd_engine::gp::exact::GpModel;
use travd_engine::hyper::fit::fit_gpr;
use travd_engine::hyper::options::FitOptions;
use travd_engine::kernels::kernel::{Kernel, KernelKind};

#[derive(Deserialize)]
struct Fixture {
    predictions: Vec<PredictionCase>,
    fits: Vec<FitCase>,
}

#[derive(Deserialize)]
struct PredictionCase {
    name: String,
    hyperparameters: Kernel,
    noise_variance: f64,
    x: Vec<Vec<f64>>,
    y: Vec<f64>,
    xq: Vec<Vec<f64>>,
    latent_mean: Vec<f64>,
    latent_variance: Vec<f64>,
}

#[derive(Deserialize)]
struct FitCase {
    name: String,
    x: Vec<Vec<f64>>,
    y: Vec<f64>,
    log_marginal_likelihood: f64,
}

fn fixture() -> Fixture {
    let text = include_str!("../fixtures/sklearn_reference.json");
    serde_json::from_str(text).expect("fixture parses")
}

#[test]
fn predictions_match_sklearn_at_fixed_hyperparameters() {
    for case in fixture().predictions {
        let data = Dataset::new(&case.x, &case.y).unwrap();
        let norm = Normalization::of(data.y(), "y").unwrap();
        let gp = GpModel::new(data, case.hyperparameters, case.noise_variance, norm).unwrap();
        let xq = points(&case.xq).unwrap();
        let p = gp.predict(xq.as_ref()).unwrap();
        for i in 0..case.xq.len() {
            assert!(
                (p.mean[i] - case.latent_mean[i]).abs() <= 1e-8,
                "{} mean[{i}]: {} vs {}",
                case.name,
                p.mean[i],
                case.latent_mean[i]
            );
            assert!(
                (p.latent_variance[i] - case.latent_variance[i]).abs() <= 1e-8,
                "{} var[{i}]: {} vs {}",
                case.name,
                p.latent_variance[i],
                case.latent_variance[i]
            );
        }
    }
}

#[test]
fn fitted_log_marginal_likelihood_is_at_least_sklearns() {
    for case in fixture().fits {
        let data = Dataset::new(&case.x, &case.y).unwrap();
        let (_, report) =
            fit_gpr(data, KernelKind::SquaredExponential, &FitOptions::default()).unwrap();
        assert!(
            report.log_marginal_likelihood >= case.log_marginal_likelihood - 1e-3,
            "{}: ours {} sklearn {}",
            case.name,
            report.log_marginal_likelihood,
            case.log_marginal_likelihood
        );
    }
}

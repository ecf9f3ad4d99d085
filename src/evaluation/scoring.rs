//! Scoring a predictive distribution on held-out points (method.md §7).

use serde::{Deserialize, Serialize};

use travd_engine::base::data::Dataset;
use travd_engine::base::error::Result;
use travd_engine::gp::exact::{GaussianPrediction, GpModel};
use travd_engine::metrics::{kld, loglik, rmse};
use travd_engine::mixture::gaussian_mixture::Mixture;
use travd_engine::mixture::mstgpr::MixturePrediction;

/// RMSE, LOGLIK and KLD of one method on one test set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// Root mean square error of the mean.
    pub rmse: f64,
    /// Sum of log observation densities.
    pub loglik: f64,
    /// Sum of KL(reference || model) over the test points.
    pub kld: f64,
    /// Test points.
    pub n_test: usize,
}

/// Observation mixtures of an MS-TGPR prediction, one per point.
pub fn mixtures_of(prediction: &MixturePrediction) -> Vec<Mixture> {
    (0..prediction.len())
        .map(|i| prediction.observation(i))
        .collect()
}

/// Observation distributions of a GPR prediction as one-component mixtures.
pub fn gaussians_of(prediction: &GaussianPrediction) -> Vec<Mixture> {
    prediction
        .mean
        .iter()
        .zip(&prediction.variance)
        .map(|(&m, &v)| Mixture::gaussian(m, v))
        .collect()
}

/// Scores `predictive` on `test`, with `reference`'s observation predictive
/// as the KLD's q.
pub fn score(predictive: &[Mixture], test: &Dataset, reference: &GpModel) -> Result<Scores> {
    let q = reference.predict(test.x())?;
    let q_pairs: Vec<(f64, f64)> = q
        .mean
        .iter()
        .copied()
        .zip(q.variance.iter().copied())
        .collect();
    let means: Vec<f64> = predictive.iter().map(Mixture::mean).collect();
    Ok(Scores {
        rmse: rmse(&means, test.y())?,
        loglik: loglik(predictive, test.y())?,
        kld: kld(&q_pairs, predictive)?,
        n_test: test.len(),
    })
}

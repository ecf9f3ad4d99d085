//! Predictive curves along the slope axis: the data behind every figure.

use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

use travd_engine::base::data::Dataset;
use travd_engine::mixture::gaussian_mixture::Mixture;

/// The slopes every curve is drawn at: 0 to 30 degrees by 0.5.
pub fn slope_grid() -> Mat<f64> {
    Mat::from_fn(61, 1, |i, _| 0.5 * i as f64)
}

/// A predictive curve: the mean of an observation and a band around it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// What produced it.
    pub label: String,
    /// What the band is: the central 95% interval from the distribution's
    /// quantiles, or mean +/- 2 sd for the reference curves (the paper's
    /// Fig. 6/7).
    pub band: String,
    /// Slopes (degrees).
    pub x: Vec<f64>,
    /// Predictive mean.
    pub mean: Vec<f64>,
    /// Lower edge of the band.
    pub lower: Vec<f64>,
    /// Upper edge of the band.
    pub upper: Vec<f64>,
}

impl Curve {
    /// The curve of `distributions` (one per row of `x`).
    pub fn of(label: &str, x: MatRef<'_, f64>, distributions: &[Mixture]) -> Self {
        let (lower, upper) = distributions
            .iter()
            .map(|d| d.central_interval(0.95))
            .unzip();
        Self {
            label: label.to_string(),
            band: "central 95% interval (quantiles)".into(),
            x: (0..x.nrows()).map(|i| x[(i, 0)]).collect(),
            mean: distributions.iter().map(Mixture::mean).collect(),
            lower,
            upper,
        }
    }

    /// A Gaussian curve with a mean +/- 2 sd band.
    pub fn two_sd(label: &str, x: MatRef<'_, f64>, mean: &[f64], variance: &[f64]) -> Self {
        Self {
            label: label.to_string(),
            band: "mean +/- 2 sd".into(),
            x: (0..x.nrows()).map(|i| x[(i, 0)]).collect(),
            mean: mean.to_vec(),
            lower: mean
                .iter()
                .zip(variance)
                .map(|(m, v)| m - 2.0 * v.sqrt())
                .collect(),
            upper: mean
                .iter()
                .zip(variance)
                .map(|(m, v)| m + 2.0 * v.sqrt())
                .collect(),
        }
    }
}

/// A data set's (pitch, value) pairs.
pub fn points_of(data: &Dataset) -> Vec<[f64; 2]> {
    (0..data.len())
        .map(|i| [data.x()[(i, 0)], data.y()[i]])
        .collect()
}

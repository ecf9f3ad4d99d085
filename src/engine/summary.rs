//! Per-point summaries of a predictive mixture: the record the CLI prints
//! and the service returns for each query point.

use std::ops::Range;

use faer::MatRef;
use serde::{Deserialize, Serialize};

use super::fit::{default_threads, parallel_map};
use super::mstgpr::MixturePrediction;
use super::risk::p_risk;

/// One component's part in a point's prediction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComponentSummary {
    /// Source domain.
    pub source: String,
    /// Mixture weight.
    pub weight: f64,
    /// Component mean.
    pub mean: f64,
    /// Component observation variance.
    pub variance: f64,
}

/// The predictive distribution at one point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointSummary {
    /// Features of the point.
    pub x: Vec<f64>,
    /// Mixture mean.
    pub mean: f64,
    /// Variance of an observation.
    pub variance: f64,
    /// Variance of the latent function.
    pub latent_variance: f64,
    /// Central 95% interval of an observation, from the mixture quantiles.
    pub interval95: [f64; 2],
    /// P(y >= y_threshold) for an observation (eq. 17).
    pub p_risk: f64,
    /// Active components.
    pub components: Vec<ComponentSummary>,
}

/// Summarises `prediction` at the rows of `x`, with risk at `y_threshold`.
pub fn summarize(
    prediction: &MixturePrediction,
    x: MatRef<'_, f64>,
    y_threshold: f64,
) -> Vec<PointSummary> {
    // Root finding per point dominates: spread blocks of points over the cores.
    let n = prediction.len();
    let blocks: Vec<Range<usize>> = (0..n.div_ceil(BLOCK))
        .map(|b| b * BLOCK..n.min((b + 1) * BLOCK))
        .collect();
    parallel_map(blocks, default_threads(), |range| {
        summarize_range(prediction, x, y_threshold, range)
    })
    .into_iter()
    .flatten()
    .collect()
}

/// Points per unit of parallel work.
const BLOCK: usize = 1024;

fn summarize_range(
    prediction: &MixturePrediction,
    x: MatRef<'_, f64>,
    y_threshold: f64,
    range: Range<usize>,
) -> Vec<PointSummary> {
    range
        .map(|i| {
            let obs = prediction.observation(i);
            let (lo, hi) = obs.central_interval(0.95);
            PointSummary {
                x: (0..x.ncols()).map(|j| x[(i, j)]).collect(),
                mean: obs.mean(),
                variance: obs.variance(),
                latent_variance: prediction.latent(i).variance(),
                interval95: [lo, hi],
                p_risk: p_risk(&obs, y_threshold),
                components: prediction
                    .components
                    .iter()
                    .map(|(s, p)| ComponentSummary {
                        source: s.source.clone(),
                        weight: s.weight,
                        mean: p.mean[i],
                        variance: p.variance[i],
                    })
                    .collect(),
            }
        })
        .collect()
}

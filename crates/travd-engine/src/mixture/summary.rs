//! Per-point summaries of a predictive mixture: the record the CLI prints
//! and the service returns for each query point.

use std::ops::Range;
use std::sync::Arc;

use faer::MatRef;
use serde::{Deserialize, Serialize};

use crate::base::parallel::{default_threads, parallel_map};
use crate::base::support::PointSupport;
use crate::mixture::gaussian_mixture::{IntervalSolver, moments, survival};
use crate::mixture::mstgpr::MixturePrediction;

/// One component's part in a point's prediction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComponentSummary {
    /// Source domain.
    pub source: Arc<str>,
    /// The component's similarity lambda (a method may give a source
    /// several, each with its own weight).
    pub lambda: f64,
    /// Mixture weight.
    pub weight: f64,
    /// Component mean.
    pub mean: f64,
    /// Component observation variance.
    pub variance: f64,
    /// Whether this is the component under the hypothesis that the target
    /// noise grows beyond the target's samples (method.md §10.2); such a
    /// method lists each component twice, with the noise at its fitted
    /// level and grown, splitting its weight.
    #[serde(default)]
    pub grown_noise: bool,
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
    /// P(y >= y_threshold) for an observation (eq. 17), when there is a
    /// threshold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p_risk: Option<f64>,
    /// Where the point stands on the model's data (method.md §12).
    pub support: PointSupport,
    /// Active components.
    pub components: Vec<ComponentSummary>,
}

/// One source's part in a mixture, over its components.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SourceSummary {
    /// Source domain.
    pub source: String,
    /// Total weight of its components.
    pub weight: f64,
    /// Weight-averaged lambda of its components (the posterior mean of
    /// lambda for a method that spreads a source over several); the plain
    /// mean when all its weights are 0.
    pub lambda: f64,
    /// How many components it has.
    pub components: usize,
}

/// Each source's total weight and mean lambda, in the mixture's order of
/// first appearance.
pub fn summarize_sources(prediction: &MixturePrediction) -> Vec<SourceSummary> {
    let mut out: Vec<(SourceSummary, f64)> = Vec::new();
    for s in &prediction.components {
        let at = match out.iter().position(|(o, _)| *o.source == *s.source) {
            Some(at) => at,
            None => {
                out.push((
                    SourceSummary {
                        source: s.source.to_string(),
                        weight: 0.0,
                        lambda: 0.0,
                        components: 0,
                    },
                    0.0,
                ));
                out.len() - 1
            }
        };
        let (o, plain) = &mut out[at];
        o.weight += s.weight;
        o.lambda += s.weight * s.lambda;
        // A grown-noise twin (§10.2) is the same component.
        if !s.grown_noise {
            o.components += 1;
            *plain += s.lambda;
        }
    }
    out.into_iter()
        .map(|(mut o, plain)| {
            o.lambda = if o.weight > 0.0 {
                o.lambda / o.weight
            } else {
                plain / o.components as f64
            };
            o
        })
        .collect()
}

/// Summarises `prediction` at the rows of `x`, with risk at `y_threshold`
/// if there is one, each point with its components.
pub fn summarize(
    prediction: &MixturePrediction,
    x: MatRef<'_, f64>,
    y_threshold: Option<f64>,
) -> Vec<PointSummary> {
    summarize_points(prediction, x, y_threshold, true)
}

/// [`summarize`], each point's `components` left empty unless
/// `with_components`: an answer that does not list them does not build
/// them (one name and one entry per component and point).
pub fn summarize_points(
    prediction: &MixturePrediction,
    x: MatRef<'_, f64>,
    y_threshold: Option<f64>,
    with_components: bool,
) -> Vec<PointSummary> {
    // Root finding per point dominates: spread blocks of points over the cores.
    let n = prediction.len();
    let blocks: Vec<Range<usize>> = (0..n.div_ceil(BLOCK))
        .map(|b| b * BLOCK..n.min((b + 1) * BLOCK))
        .collect();
    parallel_map(blocks, default_threads(), |range| {
        summarize_range(prediction, x, y_threshold, with_components, range)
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
    y_threshold: Option<f64>,
    with_components: bool,
    range: Range<usize>,
) -> Vec<PointSummary> {
    let mut solver = IntervalSolver::default();
    // Names of this block's own: threads cloning one Arc would contend on
    // its count, once per component and point.
    let names: Vec<Arc<str>> = if with_components {
        prediction
            .components
            .iter()
            .map(|s| Arc::from(&*s.source))
            .collect()
    } else {
        Vec::new()
    };
    range
        .map(|i| {
            let at = prediction.at(i);
            let observation = solver.solve(at.weights, at.means, at.variances, 0.95);
            let (lo, hi) = observation.interval;
            PointSummary {
                x: (0..x.ncols()).map(|j| x[(i, j)]).collect(),
                mean: observation.mean,
                variance: observation.variance,
                latent_variance: moments(at.weights, at.means, at.latent_variances).1,
                interval95: [lo, hi],
                // eq. 17, as risk::p_risk has it, on the borrowed components.
                p_risk: y_threshold.map(|t| survival(at.weights, at.means, at.variances, t)),
                support: prediction.support[i],
                components: prediction
                    .components
                    .iter()
                    .zip(&names)
                    .zip(at.means.iter().zip(at.variances))
                    .map(|((s, name), (&mean, &variance))| ComponentSummary {
                        source: name.clone(),
                        lambda: s.lambda,
                        weight: s.weight,
                        mean,
                        variance,
                        grown_noise: s.grown_noise,
                    })
                    .collect(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mixture::mstgpr::SourceWeight;
    use crate::transfer::prior::ComponentPrediction;

    fn component(source: &str, lambda: f64, weight: f64) -> (SourceWeight, ComponentPrediction) {
        let point = ComponentPrediction {
            mean: vec![0.1],
            latent_variance: vec![0.01],
            variance: vec![0.02],
        };
        let weight = SourceWeight {
            source: source.into(),
            lambda,
            weight,
            grown_noise: false,
        };
        (weight, point)
    }

    #[test]
    fn a_source_sums_its_weights_and_averages_its_lambdas_by_weight() {
        let prediction = MixturePrediction::from_components(
            vec![
                component("gravel", 0.2, 0.1),
                component("sand", 0.9, 0.5),
                component("gravel", 0.6, 0.3),
                component("rock", 0.1, 0.0),
                component("rock", 0.3, 0.0),
            ],
            Vec::new(),
        );
        let sources = summarize_sources(&prediction);
        let names: Vec<&str> = sources.iter().map(|s| s.source.as_str()).collect();
        assert_eq!(names, ["gravel", "sand", "rock"]);
        // gravel: weight 0.4, lambda (0.1 * 0.2 + 0.3 * 0.6) / 0.4 = 0.5.
        assert!((sources[0].weight - 0.4).abs() < 1e-15);
        assert!((sources[0].lambda - 0.5).abs() < 1e-15);
        assert_eq!(sources[0].components, 2);
        assert_eq!((sources[1].weight, sources[1].lambda), (0.5, 0.9));
        // No weight: the plain mean, (0.1 + 0.3) / 2.
        assert_eq!(sources[2].weight, 0.0);
        assert!((sources[2].lambda - 0.2).abs() < 1e-15);
    }
}

//! The joint predictive of a mixture at several points (method.md §11.1):
//! the mixture is over models, one draw of a component serving every point.

use faer::MatRef;

use crate::base::error::{EngineError, Result};
use crate::base::rng::SeededRng;
use crate::gp::joint::{JointGaussian, JointSampler};
use crate::mixture::gaussian_mixture::Mixture;
use crate::mixture::mstgpr::MsTgpr;
use crate::transfer::prior::SourceJoint;

/// `sum_c w_c N(mean_c, Sigma_c)` over the same n points.
#[derive(Debug, Clone, PartialEq)]
pub struct JointMixture {
    /// Component weights (positive, sum 1).
    pub weights: Vec<f64>,
    /// The components.
    pub components: Vec<JointGaussian>,
}

impl JointMixture {
    /// A mixture; every component must cover the same points.
    pub fn new(weights: Vec<f64>, components: Vec<JointGaussian>) -> Result<Self> {
        let total: f64 = weights.iter().sum();
        if components.is_empty()
            || weights.len() != components.len()
            || weights.iter().any(|w| !(w.is_finite() && *w >= 0.0))
            || (total - 1.0).abs() > 1e-9
        {
            return Err(EngineError::InvalidParameter {
                name: "weights",
                reason: format!(
                    "need one non-negative weight per component summing to 1, got {weights:?}"
                ),
            });
        }
        let n = components[0].len();
        if let Some(c) = components.iter().find(|c| c.len() != n) {
            return Err(EngineError::DimensionMismatch {
                what: "joint component points",
                expected: n,
                got: c.len(),
            });
        }
        Ok(Self {
            weights,
            components,
        })
    }

    /// A single Gaussian (a reference GPR's predictive).
    pub fn single(component: JointGaussian) -> Self {
        Self {
            weights: vec![1.0],
            components: vec![component],
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.components[0].len()
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The marginal mixture at point i (what a point query gives).
    pub fn marginal(&self, i: usize, observed: bool) -> Mixture {
        Mixture {
            weights: self.weights.clone(),
            means: self.components.iter().map(|c| c.mean[i]).collect(),
            variances: self
                .components
                .iter()
                .map(|c| c.variance(i, observed))
                .collect(),
        }
    }
}

impl MsTgpr {
    /// The joint predictive at the rows of `x`: each active component's
    /// latent Gaussian over all of them (method.md §11.1), once per noise
    /// hypothesis (§10.2). What a source's components share (its kernel
    /// and reduction between the points) is made once per source.
    pub fn predict_joint(&self, x: MatRef<'_, f64>) -> Result<JointMixture> {
        let mut weights = Vec::new();
        let mut components = Vec::new();
        let grown_noise = self.grown_noise();
        let mut shared: Vec<SourceJoint> = Vec::new();
        for (source, gpr) in self.active_components() {
            let at = match shared.iter().position(|s| gpr.shares_source(s)) {
                Some(at) => at,
                None => {
                    shared.push(gpr.source_joint(x)?);
                    shared.len() - 1
                }
            };
            let joint = gpr.predict_joint_sharing(x, &shared[at])?;
            if grown_noise.is_none() {
                weights.push(source.weight);
                components.push(joint);
                continue;
            }
            // §10.2: the same latent Gaussian under both noise hypotheses.
            let [fitted, grown] = grown_noise.split(source.weight);
            let twin = JointGaussian {
                noise_variance: gpr.grown_noise_variance(x),
                ..joint.clone()
            };
            weights.extend([fitted, grown]);
            components.extend([joint, twin]);
        }
        JointMixture::new(weights, components)
    }
}

/// Draws of a joint mixture: a component by its weight, then its draw.
#[derive(Debug, Clone)]
pub struct MixtureSampler {
    cumulative: Vec<f64>,
    components: Vec<JointSampler>,
}

impl MixtureSampler {
    /// The sampler of `m`.
    pub fn new(m: &JointMixture) -> Self {
        let mut total = 0.0;
        let cumulative = m
            .weights
            .iter()
            .map(|w| {
                total += w;
                total
            })
            .collect();
        Self {
            cumulative,
            components: m.components.iter().map(JointSampler::new).collect(),
        }
    }

    /// One draw at every point into `out`.
    pub fn draw(&self, rng: &mut SeededRng, observed: bool, z: &mut Vec<f64>, out: &mut [f64]) {
        let u = rng.uniform() * self.cumulative.last().copied().unwrap_or(1.0);
        let c = self
            .cumulative
            .iter()
            .position(|&c| u < c)
            .unwrap_or(self.components.len() - 1);
        self.components[c].draw(rng, observed, z, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    #[test]
    fn a_mixture_needs_weights_summing_to_one() {
        let g = JointGaussian::new(vec![0.0], Mat::from_fn(1, 1, |_, _| 1.0), vec![0.0]);
        assert!(JointMixture::new(vec![0.5], vec![g.clone()]).is_err());
        assert!(JointMixture::new(vec![1.0], vec![g]).is_ok());
    }
}

//! Observation noise that grows with the inputs (method.md §10.2). Slip
//! scatters more on steep ground than on gentle ground, while a target's
//! noise is learned from its gentle samples alone: the sources, driven on
//! every slope, say how fast it grows.

use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::base::error::{EngineError, Result};
use crate::base::linalg::Cholesky;

/// Squared residuals are floored at this share of their mean before the
/// log: an exact zero would weigh infinitely in the regression.
const FLOOR: f64 = 1e-8;

/// How the noise variance of a domain changes with the inputs,
/// `s2(x) = s2(c) exp(b^T (x - c))`: `b`, per unit of each feature.
/// Empty is no growth.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct NoiseGrowth(Vec<f64>);

impl NoiseGrowth {
    /// No growth: the noise is the same everywhere.
    pub fn none() -> Self {
        Self(Vec::new())
    }

    /// The growth `b` per feature.
    pub fn from_rates(rates: Vec<f64>) -> Self {
        Self(rates)
    }

    /// `b`, per unit of each feature (empty: none).
    pub fn rates(&self) -> &[f64] {
        &self.0
    }

    /// Whether the noise is the same everywhere.
    pub fn is_none(&self) -> bool {
        self.0.iter().all(|b| *b == 0.0)
    }

    /// `s2(x) / s2_T = exp(sum_j b_j (x_j - clamp(x_j, lo_j, hi_j)))`: 1
    /// inside the box `[lo, hi]` of the target's inputs, where sigma_T was
    /// learned, and growing (or shrinking) as `b` says outside it.
    pub fn factor(&self, x: &[f64], lo: &[f64], hi: &[f64]) -> f64 {
        let exponent: f64 = self
            .0
            .iter()
            .zip(x.iter().zip(lo.iter().zip(hi)))
            .map(|(b, (x, (lo, hi)))| b * (x - x.clamp(*lo, *hi)))
            .sum();
        exponent.min(700.0).exp()
    }

    /// Harvey's (1976) estimator of a multiplicative heteroscedastic
    /// model: the least-squares slope of `ln r_i^2` on `[1, x_i - mean x]`.
    /// `ln` of a scaled chi-square is its scale's log plus a constant, so
    /// the slope is `b`, and the level is left to the noise variance
    /// fitted with the kernel. Centred inputs make a feature that never
    /// varies a zero column, whose rate comes out 0.
    pub fn of_residuals(x: MatRef<'_, f64>, residuals: &[f64]) -> Self {
        let (n, d) = (x.nrows(), x.ncols());
        if n <= d + 1 {
            return Self(vec![0.0; d]);
        }
        let means: Vec<f64> = (0..d)
            .map(|j| x.col(j).iter().sum::<f64>() / n as f64)
            .collect();
        let mean_sq = residuals.iter().map(|r| r * r).sum::<f64>() / n as f64;
        let floor = FLOOR * mean_sq.max(f64::MIN_POSITIVE);
        // Normal equations X^T X beta = X^T z, one pass.
        let mut xtx = Mat::<f64>::zeros(d + 1, d + 1);
        let mut xtz = vec![0.0; d + 1];
        let mut row = vec![1.0; d + 1];
        for (i, r) in residuals.iter().enumerate() {
            let z = (r * r).max(floor).ln();
            for j in 0..d {
                row[j + 1] = x[(i, j)] - means[j];
            }
            for a in 0..=d {
                xtz[a] += row[a] * z;
                for b in 0..=d {
                    xtx[(a, b)] += row[a] * row[b];
                }
            }
        }
        match Cholesky::factor(xtx.as_ref()) {
            Ok(chol) => {
                let beta = chol.solve_vec(&xtz);
                Self(beta[1..].to_vec())
            }
            Err(_) => Self(vec![0.0; d]),
        }
    }
}

/// The share of a mixture's weight on the hypothesis that the target's
/// noise grows beyond its samples as each component's source says, the
/// rest on noise at its fitted level everywhere (§10.2). The target's
/// samples lie where the two agree, so their likelihood leaves it at its
/// prior; 0 keeps the paper's homoscedastic target.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GrownNoiseWeight(f64);

impl GrownNoiseWeight {
    /// Noise at its fitted level everywhere (the paper's model).
    pub const NONE: Self = Self(0.0);

    /// Even odds: with nothing in the target's samples to tell the two
    /// hypotheses apart, neither is favoured (`marginal_open`'s, §10.2).
    pub const EVEN: Self = Self(0.5);

    /// A weight in [0, 1].
    pub fn new(weight: f64) -> Result<Self> {
        if !(0.0..=1.0).contains(&weight) {
            return Err(EngineError::InvalidParameter {
                name: "grown_noise_weight",
                reason: format!("must be in [0, 1], got {weight}"),
            });
        }
        Ok(Self(weight))
    }

    /// The weight.
    pub fn get(self) -> f64 {
        self.0
    }

    /// Whether the grown hypothesis carries any weight.
    pub fn is_none(self) -> bool {
        self.0 == 0.0
    }

    /// A component of weight `w` as its two hypotheses' weights: noise at
    /// its fitted level, then grown.
    pub fn split(self, w: f64) -> [f64; 2] {
        [w * (1.0 - self.0), w * self.0]
    }
}

#[cfg(test)]
mod tests {
    use faer::Mat;

    use super::*;
    use crate::base::rng::SeededRng;

    /// Residuals drawn with variance `exp(0.1 x)` on [0, 20]: the estimate
    /// is 0.1 to within its sampling error (sd of ln chi-square 2.2 over
    /// 20,000 draws and a 20-wide range: about 0.003).
    #[test]
    fn recovers_a_known_growth_and_ignores_a_constant_feature() {
        let mut rng = SeededRng::new(3);
        let n = 20_000;
        let x = Mat::from_fn(n, 2, |i, j| {
            if j == 0 {
                20.0 * i as f64 / n as f64
            } else {
                4.0
            }
        });
        let r: Vec<f64> = (0..n)
            .map(|i| 0.3 * (0.05 * x[(i, 0)]).exp() * rng.normal())
            .collect();
        let g = NoiseGrowth::of_residuals(x.as_ref(), &r);
        assert!((g.rates()[0] - 0.1).abs() < 0.01, "{:?}", g.rates());
        assert!(g.rates()[1].abs() < 1e-9, "{:?}", g.rates());
    }

    /// `exp(b^T d)` with d the distance outside the box, per feature, and 1
    /// inside it or without growth.
    #[test]
    fn the_factor_is_the_exponential_of_the_rate_times_the_distance_outside() {
        let g = NoiseGrowth::from_rates(vec![0.1, -0.5]);
        let (lo, hi) = ([0.0, 0.0], [5.0, 2.0]);
        let f = g.factor(&[12.0, -1.0], &lo, &hi);
        assert!((f - (0.1f64 * 7.0 + 0.5).exp()).abs() < 1e-15, "{f}");
        assert_eq!(g.factor(&[3.0, 1.0], &lo, &hi), 1.0);
        assert_eq!(NoiseGrowth::none().factor(&[12.0], &[0.0], &[5.0]), 1.0);
        assert!(NoiseGrowth::from_rates(vec![0.0]).is_none());
    }
}

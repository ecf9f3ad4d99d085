//! A one-dimensional Gaussian mixture (method.md §4): the predictive
//! distribution of MS-TGPR at one point. Quantiles come from solving the
//! mixture's CDF, never from mean +/- k sd, because the mixture is not
//! Gaussian.

use crate::base::normal;
use crate::base::simd::{MulAdd, Vectorizable, vectorized};

/// `sum_i w_i N(m_i, v_i)` with weights summing to one.
#[derive(Debug, Clone, PartialEq)]
pub struct Mixture {
    /// Component weights (positive, sum 1).
    pub weights: Vec<f64>,
    /// Component means.
    pub means: Vec<f64>,
    /// Component variances (positive).
    pub variances: Vec<f64>,
}

impl Mixture {
    /// A single Gaussian.
    pub fn gaussian(mean: f64, variance: f64) -> Self {
        Self {
            weights: vec![1.0],
            means: vec![mean],
            variances: vec![variance],
        }
    }

    fn components(&self) -> impl Iterator<Item = (f64, f64, f64)> + '_ {
        self.weights
            .iter()
            .zip(&self.means)
            .zip(&self.variances)
            .map(|((w, m), v)| (*w, *m, v.max(f64::MIN_POSITIVE)))
    }

    /// Mixture mean `sum w_i m_i`.
    pub fn mean(&self) -> f64 {
        moments(&self.weights, &self.means, &self.variances).0
    }

    /// Mixture variance `sum w_i (v_i + m_i^2) - mean^2`.
    pub fn variance(&self) -> f64 {
        moments(&self.weights, &self.means, &self.variances).1
    }

    /// Density at y.
    pub fn pdf(&self, y: f64) -> f64 {
        self.components()
            .map(|(w, m, v)| {
                let s = v.sqrt();
                w * normal::pdf((y - m) / s) / s
            })
            .sum()
    }

    /// Log density at y, stable when every component's density underflows.
    pub fn log_pdf(&self, y: f64) -> f64 {
        let logs: Vec<f64> = self
            .components()
            .filter(|(w, _, _)| *w > 0.0)
            .map(|(w, m, v)| normal::ln(w) + normal::log_density(y, m, v))
            .collect();
        log_sum_exp(&logs)
    }

    /// P(Y <= y).
    pub fn cdf(&self, y: f64) -> f64 {
        self.components()
            .map(|(w, m, v)| w * normal::cdf((y - m) / v.sqrt()))
            .sum::<f64>()
            .clamp(0.0, 1.0)
    }

    /// P(Y >= y), accurate in the upper tail.
    pub fn sf(&self, y: f64) -> f64 {
        survival(&self.weights, &self.means, &self.variances, y)
    }

    /// The p-quantile, by safeguarded Householder iteration (order 3) on
    /// the CDF inside a bracket that always contains it. `p` is clamped into (0, 1).
    pub fn quantile(&self, p: f64) -> f64 {
        let mut parts = Standardised::default();
        parts.refill(&self.weights, &self.means, &self.variances);
        let [q] = parts.quantiles([p], self.mean(), self.variance().sqrt());
        q
    }

    /// The central interval holding probability `level` (0.95 for the 95%
    /// interval): the (1-level)/2 and (1+level)/2 quantiles.
    pub fn central_interval(&self, level: f64) -> (f64, f64) {
        IntervalSolver::default()
            .solve(&self.weights, &self.means, &self.variances, level)
            .interval
    }

    /// Conditional value at risk of the upper tail: `E[Y | Y >= q_alpha]`,
    /// the mean of the worst (1 - alpha) share of outcomes. Closed form per
    /// component: `E[Y 1{Y>=q}] = m (1 - Phi(z)) + s phi(z)`, `z = (q-m)/s`.
    pub fn cvar_upper(&self, alpha: f64) -> f64 {
        let q = self.quantile(alpha);
        let tail_mass = self.sf(q);
        if tail_mass <= 0.0 {
            return q;
        }
        let partial: f64 = self
            .components()
            .map(|(w, m, v)| {
                let s = v.sqrt();
                let z = (q - m) / s;
                w * (m * normal::sf(z) + s * normal::pdf(z))
            })
            .sum();
        (partial / tail_mass).max(q)
    }
}

/// Mean and variance of `sum w_i N(m_i, v_i)`: the variance in the
/// centred form `sum w_i (v_i + (m_i - mean)^2)`, the same value as `sum
/// w_i (v_i + m_i^2) - mean^2` without its cancellation.
pub fn moments(weights: &[f64], means: &[f64], variances: &[f64]) -> (f64, f64) {
    let mean: f64 = weights.iter().zip(means).map(|(w, m)| w * m).sum();
    let variance = weights
        .iter()
        .zip(means)
        .zip(variances)
        .map(|((w, m), v)| w * (v.max(f64::MIN_POSITIVE) + (m - mean).powi(2)))
        .sum();
    (mean, variance)
}

/// `P(Y >= y)` for `sum w_i N(m_i, v_i)` given as slices, accurate in the
/// upper tail.
pub fn survival(weights: &[f64], means: &[f64], variances: &[f64], y: f64) -> f64 {
    weights
        .iter()
        .zip(means)
        .zip(variances)
        .map(|((w, m), v)| w * normal::sf((y - m) / v.max(f64::MIN_POSITIVE).sqrt()))
        .sum::<f64>()
        .clamp(0.0, 1.0)
}

/// A mixture's moments and central interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MixtureStatistics {
    /// Mean.
    pub mean: f64,
    /// Variance.
    pub variance: f64,
    /// The central interval of the level asked for.
    pub interval: (f64, f64),
}

/// Central intervals of one mixture after another, given as slices, with
/// one buffer for all: a query's points summarised without an allocation
/// per point.
#[derive(Debug, Default)]
pub struct IntervalSolver {
    parts: Standardised,
}

impl IntervalSolver {
    /// The moments and the central interval holding probability `level` of
    /// `sum w_i N(m_i, v_i)`: its (1-level)/2 and (1+level)/2 quantiles.
    pub fn solve(
        &mut self,
        weights: &[f64],
        means: &[f64],
        variances: &[f64],
        level: f64,
    ) -> MixtureStatistics {
        let tail = 0.5 * (1.0 - level);
        let (mean, variance) = moments(weights, means, variances);
        let sd = variance.sqrt();
        self.parts.refill(weights, means, variances);
        MixtureStatistics {
            mean,
            variance,
            interval: {
                let [lo, hi] = self.parts.quantiles([tail, 1.0 - tail], mean, sd);
                (lo, hi)
            },
        }
    }
}

/// A mixture's components as weights, means and `1/s`, made once for a
/// root search that evaluates the CDF many times; one array each, so the
/// loops over them vectorise.
#[derive(Debug, Default)]
struct Standardised {
    weight: Vec<f64>,
    mean: Vec<f64>,
    inv_sd: Vec<f64>,
}

impl Standardised {
    fn refill(&mut self, weights: &[f64], means: &[f64], variances: &[f64]) {
        self.weight.clear();
        self.weight.extend_from_slice(weights);
        self.mean.clear();
        self.mean.extend_from_slice(means);
        self.inv_sd.clear();
        self.inv_sd.extend(
            variances
                .iter()
                .map(|v| 1.0 / v.max(f64::MIN_POSITIVE).sqrt()),
        );
    }

    /// The `ps`-quantiles (see [`Self::quantile`]), the root searches
    /// compiled for the best instruction set at hand.
    fn quantiles<const N: usize>(&self, ps: [f64; N], mean: f64, sd: f64) -> [f64; N] {
        struct Search<'a, const N: usize> {
            parts: &'a Standardised,
            ps: [f64; N],
            mean: f64,
            sd: f64,
        }
        impl<const N: usize> Vectorizable for Search<'_, N> {
            type Output = [f64; N];
            #[inline(always)]
            fn run<M: MulAdd, S: pulp::Simd>(self, _simd: S) -> [f64; N] {
                // A loop, not a closure: a closure is compiled apart,
                // without the instruction set this body is compiled for.
                let mut out = [0.0; N];
                for (q, p) in out.iter_mut().zip(self.ps) {
                    *q = self.parts.quantile::<M>(p, self.mean, self.sd);
                }
                out
            }
        }
        vectorized(Search {
            parts: self,
            ps,
            mean,
            sd,
        })
    }

    /// `F(y)` and its first three derivatives: the CDF, the density
    /// `sum w phi(z) / s`, its slope `-sum w phi(z) z / s^2` and curvature
    /// `sum w phi(z) (z^2 - 1) / s^3`, from one pass.
    #[inline(always)]
    fn cdf_with_derivatives<M: MulAdd>(&self, y: f64) -> [f64; 4] {
        const CHUNK: usize = 16;
        let [mut cdf, mut pdf, mut slope, mut curvature] = [0.0; 4];
        let chunks = self
            .weight
            .chunks(CHUNK)
            .zip(self.mean.chunks(CHUNK))
            .zip(self.inv_sd.chunks(CHUNK));
        for ((weight, mean), inv_sd) in chunks {
            // A chunk at a time, the per-component work in loops without a
            // running sum, which vectorise: the exponentials, then the CDFs.
            let n = weight.len();
            let mut z = [0.0; CHUNK];
            let mut density = [0.0; CHUNK];
            for ((z, d), (m, inv_s)) in z.iter_mut().zip(&mut density).zip(mean.iter().zip(inv_sd))
            {
                *z = (y - m) * inv_s;
                *d = -0.5 * *z * *z;
            }
            normal::exp_nonpositive::<M>(&mut density[..n]);
            let mut phi = [0.0; CHUNK];
            for ((phi, &z), &e) in phi[..n].iter_mut().zip(&z).zip(&density) {
                // The root search needs F to absolute accuracy only.
                *phi = normal::cdf_from_density_exp(z, e);
            }
            for (((&z, &e), &phi), (&w, &inv_s)) in z
                .iter()
                .zip(&density)
                .zip(&phi)
                .zip(weight.iter().zip(inv_sd))
            {
                let density = w * e * normal::INV_SQRT_2PI * inv_s;
                cdf += w * phi;
                pdf += density;
                slope -= density * z * inv_s;
                curvature += density * (z * z - 1.0) * inv_s * inv_s;
            }
        }
        [cdf.clamp(0.0, 1.0), pdf, slope, curvature]
    }

    /// The p-quantile of a mixture with this `mean` and standard deviation
    /// `sd`, by Householder's method of order 3 on `f = F - p`: the step
    /// `f (6 f1^2 - 3 f f2) / (6 f1^3 - 6 f f1 f2 + f^2 f3)` (`fk` the k-th
    /// derivative) converges with order 4 near the root, so the error after
    /// a step of size `h` is of order `h^4 / l^3`, with `l = min(sd, f1 /
    /// |f2|)` the length over which the density changes by its own size.
    /// Once such a step is below `SETTLED l` the error left is below 1e-16
    /// l and the point is returned without another evaluation. A step more
    /// than twice or less than half Newton's is replaced by Newton's, and
    /// one that leaves the bracket bisects.
    #[inline(always)]
    fn quantile<M: MulAdd>(&self, p: f64, mean: f64, sd: f64) -> f64 {
        const SETTLED: f64 = 1e-4;
        let p = p.clamp(1e-15, 1.0 - 1e-15);
        let (mut lo, mut hi) = self.bracket(p);
        // Start from the moment-matched Gaussian: exact for one component.
        let mut x = (mean + normal::quantile_approx(p) * sd).clamp(lo, hi);
        for _ in 0..200 {
            let [cdf, d1, d2, d3] = self.cdf_with_derivatives::<M>(x);
            let f = cdf - p;
            if f.abs() <= 1e-15 {
                return x;
            }
            if f > 0.0 {
                hi = x;
            } else {
                lo = x;
            }
            let (step, high_order) = if d1 > 0.0 {
                let newton = f / d1;
                let step = f * (6.0 * d1 * d1 - 3.0 * f * d2)
                    / (6.0 * d1 * d1 * d1 - 6.0 * f * d1 * d2 + f * f * d3);
                // Far from the root the higher terms can mislead.
                if (0.5..=2.0).contains(&(step / newton)) {
                    (step, true)
                } else {
                    (newton, false)
                }
            } else {
                (f64::NAN, false)
            };
            let next = x - step;
            if next > lo && next < hi {
                x = next;
                let scale = sd.min(d1 / d2.abs());
                if high_order && step.abs() <= SETTLED * scale {
                    return x;
                }
            } else {
                x = 0.5 * (lo + hi);
            }
            if hi - lo <= 1e-14 * (1.0 + x.abs()) {
                break;
            }
        }
        x
    }

    /// An interval holding the p-quantile: the mixture's CDF is a weighted
    /// mean of its components', so it is at most p at the smallest
    /// component p-quantile and at least p at the largest. The normal
    /// quantile's approximation (relative error ~1e-9) is padded by 1e-6
    /// sd on each side.
    #[inline(always)]
    fn bracket(&self, p: f64) -> (f64, f64) {
        let z = normal::quantile_approx(p);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (&m, &inv_s) in self.mean.iter().zip(&self.inv_sd) {
            lo = lo.min(m + (z - 1e-6) / inv_s);
            hi = hi.max(m + (z + 1e-6) / inv_s);
        }
        (lo, hi.max(lo + f64::EPSILON))
    }
}

/// log sum exp, stable.
pub fn log_sum_exp(values: &[f64]) -> f64 {
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return max;
    }
    max + normal::ln(values.iter().map(|v| normal::exp(v - max)).sum::<f64>())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bimodal() -> Mixture {
        Mixture {
            weights: vec![0.3, 0.7],
            means: vec![0.1, 0.8],
            variances: vec![0.01, 0.04],
        }
    }

    #[test]
    fn moments_match_formulas() {
        let m = bimodal();
        let mean = 0.3 * 0.1 + 0.7 * 0.8;
        let second = 0.3 * (0.01 + 0.01) + 0.7 * (0.04 + 0.64);
        assert!((m.mean() - mean).abs() < 1e-15);
        assert!((m.variance() - (second - mean * mean)).abs() < 1e-14);
    }

    #[test]
    fn quantiles_invert_the_cdf() {
        let m = bimodal();
        for p in [1e-9, 0.001, 0.025, 0.3, 0.5, 0.7, 0.975, 0.999, 1.0 - 1e-9] {
            let q = m.quantile(p);
            assert!((m.cdf(q) - p).abs() < 1e-12, "p {p}: cdf(q) {}", m.cdf(q));
        }
        let (lo, hi) = m.central_interval(0.95);
        assert!((m.cdf(hi) - m.cdf(lo) - 0.95).abs() < 1e-12);
    }

    /// Many components, narrow and wide, near and far apart: every
    /// quantile inverts the CDF to 2e-15, tails included.
    #[test]
    fn quantiles_of_a_twenty_component_mixture_invert_the_cdf() {
        let n = 20;
        let raw: Vec<f64> = (0..n).map(|i| 1.0 + ((i * 7) % 5) as f64).collect();
        let total: f64 = raw.iter().sum();
        let spread = Mixture {
            weights: raw.iter().map(|w| w / total).collect(),
            means: (0..n)
                .map(|i| 0.1 * i as f64 + 0.5 * ((i % 3) as f64))
                .collect(),
            variances: (0..n).map(|i| 1e-4 * (1 + (i * 13) % 40) as f64).collect(),
        };
        for m in [spread, bimodal()] {
            for p in [
                1e-12,
                1e-6,
                0.001,
                0.025,
                0.2,
                0.5,
                0.8,
                0.975,
                0.999,
                1.0 - 1e-9,
            ] {
                let q = m.quantile(p);
                let err = (m.cdf(q) - p).abs();
                assert!(err < 2e-15, "p {p}: cdf(q) - p = {err:e}");
            }
        }
    }

    #[test]
    fn the_bracket_holds_the_quantile() {
        let spread = Mixture {
            weights: vec![0.2, 0.5, 0.3],
            means: vec![-3.0, 0.0, 40.0],
            variances: vec![1e-6, 4.0, 100.0],
        };
        for m in [bimodal(), spread, Mixture::gaussian(1.0, 1e-12)] {
            for p in [1e-15, 1e-6, 0.025, 0.5, 0.975, 1.0 - 1e-12] {
                let mut parts = Standardised::default();
                parts.refill(&m.weights, &m.means, &m.variances);
                let (lo, hi) = parts.bracket(p);
                assert!(m.cdf(lo) <= p && m.cdf(hi) >= p, "p {p}: [{lo}, {hi}]");
                let q = m.quantile(p);
                assert!(lo <= q && q <= hi);
            }
        }
    }

    #[test]
    fn single_gaussian_quantile_is_mean_plus_z_sd() {
        let g = Mixture::gaussian(2.0, 9.0);
        assert!((g.quantile(0.975) - (2.0 + 3.0 * 1.959_963_984_540_054)).abs() < 1e-9);
    }

    #[test]
    fn cvar_of_gaussian_matches_closed_form() {
        // For N(m, s^2): CVaR_alpha = m + s phi(z_alpha) / (1 - alpha).
        let g = Mixture::gaussian(0.4, 0.01);
        let alpha = 0.9;
        let z = 1.281_551_565_544_600_5;
        let want = 0.4 + 0.1 * normal::pdf(z) / (1.0 - alpha);
        assert!((g.cvar_upper(alpha) - want).abs() < 1e-9);
    }

    #[test]
    fn log_pdf_survives_far_tails() {
        let m = bimodal();
        let far = m.log_pdf(50.0);
        assert!(far.is_finite() && far < -1000.0);
        assert!((m.log_pdf(0.5) - m.pdf(0.5).ln()).abs() < 1e-12);
    }
}

//! The two terms of a candidate's score (method.md §14.1, §14.2): the
//! information an observation carries about which mixture component
//! holds, and the share of the predictive variance it would remove at the
//! inputs of interest.

use std::sync::OnceLock;

use crate::base::normal;
use crate::base::simd::{MulAdd, Vectorizable, vectorized};

/// Nodes of the Gauss-Hermite rule used for a mixture's entropy.
const NODES: usize = 16;

/// Components lighter than this add nothing measurable to an expectation
/// over the mixture (their share is below rounding of the others'), so
/// the outer sum of the entropy skips them; the density keeps them all.
const NEGLIGIBLE_WEIGHT: f64 = 1e-12;

/// The probabilists' Gauss-Hermite rule of [`NODES`] points: nodes `t_q`
/// and weights `omega_q` (summing to 1) with `sum_q omega_q g(t_q) ~=
/// E[g(Z)]`, `Z ~ N(0, 1)`, exact for polynomials of degree below
/// `2 NODES`.
pub fn gauss_hermite() -> &'static ([f64; NODES], [f64; NODES]) {
    static RULE: OnceLock<([f64; NODES], [f64; NODES])> = OnceLock::new();
    RULE.get_or_init(hermite_rule)
}

/// The rule's nodes as roots of the orthonormal Hermite polynomial of
/// degree `NODES` (weight `e^{-x^2}`), found by Newton's method from the
/// usual asymptotic starting points, then rescaled to the standard
/// normal's weight: `t = sqrt(2) x`, `omega = w / sqrt(pi)`.
fn hermite_rule() -> ([f64; NODES], [f64; NODES]) {
    const PI_M4: f64 = 0.751_125_544_464_942_5; // pi^(-1/4)
    let n = NODES;
    let nf = n as f64;
    let (mut x, mut w) = ([0.0; NODES], [0.0; NODES]);
    let mut z = 0.0_f64;
    for i in 0..n.div_ceil(2) {
        z = match i {
            0 => (2.0 * nf + 1.0).sqrt() - 1.855_75 * (2.0 * nf + 1.0).powf(-1.0 / 6.0),
            1 => z - 1.14 * nf.powf(0.426) / z,
            2 => 1.86 * z - 0.86 * x[0],
            3 => 1.91 * z - 0.91 * x[1],
            _ => 2.0 * z - x[i - 2],
        };
        let mut derivative = 1.0;
        for _ in 0..100 {
            // The three-term recurrence of the orthonormal polynomials.
            let (mut p1, mut p2) = (PI_M4, 0.0);
            for j in 0..n {
                let p3 = p2;
                p2 = p1;
                let jf = j as f64;
                p1 = z * (2.0 / (jf + 1.0)).sqrt() * p2 - (jf / (jf + 1.0)).sqrt() * p3;
            }
            derivative = (2.0 * nf).sqrt() * p2;
            let step = p1 / derivative;
            z -= step;
            if step.abs() <= 1e-15 * z.abs().max(1.0) {
                break;
            }
        }
        x[i] = z;
        x[n - 1 - i] = -z;
        w[i] = 2.0 / (derivative * derivative);
        w[n - 1 - i] = w[i];
    }
    let sqrt_pi = std::f64::consts::PI.sqrt();
    (
        x.map(|x| std::f64::consts::SQRT_2 * x),
        w.map(|w| w / sqrt_pi),
    )
}

/// One point's mixture, `sum_k w_k N(m_k, v_k)`, as the scores read it.
#[derive(Debug, Clone, Copy)]
pub struct PointMixture<'a> {
    /// Component weights (non-negative, summing to 1).
    pub weights: &'a [f64],
    /// Component means.
    pub means: &'a [f64],
    /// Component variances of an observation (positive).
    pub variances: &'a [f64],
}

impl PointMixture<'_> {
    /// `I(y; K) = H[p(y)] - sum_k w_k H[N(m_k, v_k)]` (method.md §14.1):
    /// the information, in nats, one observation `y` carries about which
    /// component `K` holds. `H[p(y)] = -sum_k w_k E_k[ln p(y)]`, each
    /// expectation by the Gauss-Hermite rule on its own component, so a
    /// single component (or components that coincide) gives exactly 0.
    /// The result is clamped into its true bounds `[0, H(w)]`, which the
    /// quadrature's error could otherwise leave by a hair.
    pub fn component_information(&self, scratch: &mut Vec<f64>) -> f64 {
        struct Body<'a, 'b> {
            mixture: &'a PointMixture<'b>,
            scratch: &'a mut Vec<f64>,
        }
        impl Vectorizable for Body<'_, '_> {
            type Output = f64;
            #[inline(always)]
            fn run<M: MulAdd, S: pulp::Simd>(self, _simd: S) -> f64 {
                self.mixture.information::<M>(self.scratch)
            }
        }
        vectorized(Body {
            mixture: self,
            scratch,
        })
    }

    /// [`Self::component_information`] with its multiply-adds done by `M`;
    /// inlined into the instruction set's copy, so the loop over the
    /// components at each node vectorises.
    #[inline(always)]
    fn information<M: MulAdd>(&self, scratch: &mut Vec<f64>) -> f64 {
        let (nodes, node_weights) = gauss_hermite();
        let live: Vec<usize> = (0..self.weights.len())
            .filter(|&k| self.weights[k] > 0.0)
            .collect();
        let means: Vec<f64> = live.iter().map(|&k| self.means[k]).collect();
        // ln w_k - ln(2 pi v_k) / 2 and 1 / (2 v_k) of each live component.
        let offset: Vec<f64> = live
            .iter()
            .map(|&k| {
                normal::ln(self.weights[k]) - 0.5 * (normal::LN_2PI + normal::ln(self.variance(k)))
            })
            .collect();
        let curvature: Vec<f64> = live.iter().map(|&k| 0.5 / self.variance(k)).collect();
        scratch.clear();
        scratch.resize(live.len(), 0.0);
        let mut cross_entropy = 0.0;
        let mut own_entropy = 0.0;
        let mut weight_entropy = 0.0;
        for &k in &live {
            let w = self.weights[k];
            let v = self.variance(k);
            own_entropy += w * 0.5 * (1.0 + normal::LN_2PI + normal::ln(v));
            weight_entropy -= w * normal::ln(w);
            if w < NEGLIGIBLE_WEIGHT {
                continue;
            }
            let sd = v.sqrt();
            let mut expected_log_density = 0.0;
            for (t, omega) in nodes.iter().zip(node_weights) {
                let y = M::mul_add(sd, *t, self.means[k]);
                let mut max = f64::NEG_INFINITY;
                for ((e, m), (a, b)) in scratch
                    .iter_mut()
                    .zip(&means)
                    .zip(offset.iter().zip(&curvature))
                {
                    let r = y - m;
                    *e = M::mul_add(-b * r, r, *a);
                    max = max.max(*e);
                }
                scratch.iter_mut().for_each(|e| *e -= max);
                normal::exp_nonpositive::<M>(scratch);
                expected_log_density += omega * (max + normal::ln(scratch.iter().sum::<f64>()));
            }
            cross_entropy -= w * expected_log_density;
        }
        (cross_entropy - own_entropy).clamp(0.0, weight_entropy.max(0.0))
    }

    fn variance(&self, k: usize) -> f64 {
        self.variances[k].max(f64::MIN_POSITIVE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn information(weights: &[f64], means: &[f64], variances: &[f64]) -> f64 {
        PointMixture {
            weights,
            means,
            variances,
        }
        .component_information(&mut Vec::new())
    }

    #[test]
    fn the_rule_integrates_the_normal_moments_exactly() {
        let (t, omega) = gauss_hermite();
        let moment = |k: i32| t.iter().zip(omega).map(|(t, w)| w * t.powi(k)).sum::<f64>();
        // E[Z^2k] = (2k-1)!!, odd moments 0.
        for (k, want) in [
            (0, 1.0),
            (2, 1.0),
            (4, 3.0),
            (6, 15.0),
            (8, 105.0),
            (10, 945.0),
        ] {
            assert!(
                (moment(k) - want).abs() < 1e-12 * want,
                "E[Z^{k}] = {}",
                moment(k)
            );
        }
        for k in [1, 3, 5, 7] {
            assert!(moment(k).abs() < 1e-12, "E[Z^{k}] = {}", moment(k));
        }
        // E[Z^30] = 29!! = 6.2e15: the degree the rule is exact to.
        let double_factorial: f64 = (1..=29).step_by(2).map(f64::from).product();
        assert!((moment(30) / double_factorial - 1.0).abs() < 1e-9);
    }

    #[test]
    fn one_component_or_coinciding_ones_carry_no_information() {
        assert_eq!(information(&[1.0], &[0.3], &[0.01]), 0.0);
        let i = information(&[0.25, 0.75], &[0.3, 0.3], &[0.01, 0.01]);
        assert!(i.abs() < 1e-12, "{i}");
    }

    #[test]
    fn separated_components_are_told_apart_by_one_observation() {
        // Means 100 sd apart: y names its component, I = H(w).
        let i = information(&[0.5, 0.5], &[0.0, 1.0], &[1e-4, 1e-4]);
        assert!((i - std::f64::consts::LN_2).abs() < 1e-9, "{i}");
        let w = [0.2, 0.3, 0.5];
        let h: f64 = -w.iter().map(|w: &f64| w * w.ln()).sum::<f64>();
        let i = information(&w, &[0.0, 1.0, 2.0], &[1e-4; 3]);
        assert!((i - h).abs() < 1e-9, "{i} vs {h}");
    }

    #[test]
    fn partly_overlapping_components_match_a_fine_quadrature() {
        // Reference by the trapezoidal rule on 200,001 points over +/- 12 sd.
        let (w, m, v) = ([0.3, 0.7], [0.1, 0.25], [0.01, 0.0225]);
        let density = |y: f64| -> f64 {
            (0..2)
                .map(|k| {
                    w[k] * (-(y - m[k]).powi(2) / (2.0 * v[k])).exp()
                        / (2.0 * std::f64::consts::PI * v[k]).sqrt()
                })
                .sum()
        };
        let (a, b, n) = (-1.7, 2.05, 200_000);
        let h = (b - a) / n as f64;
        let entropy: f64 = (0..=n)
            .map(|i| {
                let p = density(a + i as f64 * h);
                let end = if i == 0 || i == n { 0.5 } else { 1.0 };
                if p > 0.0 { -end * h * p * p.ln() } else { 0.0 }
            })
            .sum();
        let own: f64 = (0..2)
            .map(|k| w[k] * 0.5 * (1.0 + (2.0 * std::f64::consts::PI * v[k]).ln()))
            .sum();
        let got = information(&w, &m, &v);
        assert!(got > 0.01, "{got}");
        // 16 nodes: 7e-6 off (5e-5 of the value), far below what ranks
        // one candidate above another.
        assert!(
            (got - (entropy - own)).abs() < 1e-5,
            "{got} vs {}",
            entropy - own
        );
    }
}

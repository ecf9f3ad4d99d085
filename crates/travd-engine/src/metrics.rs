//! The paper's metrics (method.md §7): RMSE of the mean, LOGLIK of the test
//! outputs under the observation predictive, KLD from the reference GPR's
//! predictive, and the risk classifier's confusion matrix.

use serde::{Deserialize, Serialize};

use crate::base::error::{EngineError, Result, ensure_finite};
use crate::mixture::gaussian_mixture::Mixture;
use crate::mixture::risk::RiskLabel;

/// Root mean square error of `predicted` against `observed`.
pub fn rmse(predicted: &[f64], observed: &[f64]) -> Result<f64> {
    check_pair(predicted.len(), observed.len())?;
    ensure_finite("predictions", predicted)?;
    ensure_finite("observations", observed)?;
    let sse: f64 = predicted
        .iter()
        .zip(observed)
        .map(|(p, o)| (p - o).powi(2))
        .sum();
    Ok((sse / observed.len() as f64).sqrt())
}

/// `sum_j log p_j(y_j)` with `p_j` the observation predictive at point j.
pub fn loglik(predictive: &[Mixture], observed: &[f64]) -> Result<f64> {
    check_pair(predictive.len(), observed.len())?;
    ensure_finite("observations", observed)?;
    Ok(predictive
        .iter()
        .zip(observed)
        .map(|(p, &y)| p.log_pdf(y))
        .sum())
}

/// KL(q || p) for two Gaussians, closed form.
pub fn kl_gaussian(q_mean: f64, q_var: f64, p_mean: f64, p_var: f64) -> f64 {
    0.5 * ((p_var / q_var).ln() + (q_var + (q_mean - p_mean).powi(2)) / p_var - 1.0)
}

/// Gauss-Legendre 8-point nodes and weights on [-1, 1].
const GL_NODES: [f64; 4] = [
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
const GL_WEIGHTS: [f64; 4] = [
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];

/// KL(q || p) with q Gaussian and p a mixture:
/// `E_q[log q] - E_q[log p]`, the first in closed form, the second by
/// composite Gauss-Legendre quadrature over q's mean +/- 12 sd (the mass
/// outside is below 1e-32). Closed form when p has one component.
pub fn kl_gaussian_mixture(q_mean: f64, q_var: f64, p: &Mixture) -> f64 {
    if p.weights.len() == 1 {
        return kl_gaussian(q_mean, q_var, p.means[0], p.variances[0]);
    }
    kl_gaussian_mixture_quadrature(q_mean, q_var, p)
}

/// The quadrature branch of [`kl_gaussian_mixture`], for any p.
pub fn kl_gaussian_mixture_quadrature(q_mean: f64, q_var: f64, p: &Mixture) -> f64 {
    let q = Mixture::gaussian(q_mean, q_var);
    let sd = q_var.sqrt();
    let (lo, hi) = (q_mean - 12.0 * sd, q_mean + 12.0 * sd);
    let panels = 96;
    let h = (hi - lo) / panels as f64;
    let mut expected_log_p = 0.0;
    for k in 0..panels {
        let mid = lo + (k as f64 + 0.5) * h;
        for (node, weight) in GL_NODES.iter().zip(&GL_WEIGHTS) {
            for y in [mid - 0.5 * h * node, mid + 0.5 * h * node] {
                expected_log_p += 0.5 * h * weight * q.pdf(y) * p.log_pdf(y);
            }
        }
    }
    let entropy_term = -0.5 * (1.0 + crate::base::normal::LN_2PI + q_var.ln());
    entropy_term - expected_log_p
}

/// `sum_j KL(q_j || p_j)`: q the reference GPR's observation predictive
/// (Gaussian) and p the model's.
pub fn kld(reference: &[(f64, f64)], predictive: &[Mixture]) -> Result<f64> {
    check_pair(predictive.len(), reference.len())?;
    Ok(reference
        .iter()
        .zip(predictive)
        .map(|(&(m, v), p)| kl_gaussian_mixture(m, v, p))
        .sum())
}

/// Counts of the High/Low classifier against the truth (High = y >= y_th).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ConfusionMatrix {
    /// Predicted High, truly High.
    pub true_high: usize,
    /// Predicted High, truly Low.
    pub false_high: usize,
    /// Predicted Low, truly High.
    pub false_low: usize,
    /// Predicted Low, truly Low.
    pub true_low: usize,
}

impl ConfusionMatrix {
    /// Tallies predicted labels against observed outputs.
    pub fn tally(predicted: &[RiskLabel], observed: &[f64], y_threshold: f64) -> Result<Self> {
        check_pair(predicted.len(), observed.len())?;
        let mut m = Self::default();
        for (p, &y) in predicted.iter().zip(observed) {
            match (p, y >= y_threshold) {
                (RiskLabel::High, true) => m.true_high += 1,
                (RiskLabel::High, false) => m.false_high += 1,
                (RiskLabel::Low, true) => m.false_low += 1,
                (RiskLabel::Low, false) => m.true_low += 1,
            }
        }
        Ok(m)
    }

    /// TP / (TP + FN) of the High class; `None` when no point is truly High.
    pub fn recall(&self) -> Option<f64> {
        let d = self.true_high + self.false_low;
        (d > 0).then(|| self.true_high as f64 / d as f64)
    }

    /// TP / (TP + FP) of the High class; `None` when nothing is predicted High.
    pub fn precision(&self) -> Option<f64> {
        let d = self.true_high + self.false_high;
        (d > 0).then(|| self.true_high as f64 / d as f64)
    }
}

fn check_pair(a: usize, b: usize) -> Result<()> {
    if a == 0 {
        return Err(EngineError::Empty { what: "test set" });
    }
    if a != b {
        return Err(EngineError::DimensionMismatch {
            what: "test set",
            expected: b,
            got: a,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmse_known_value() {
        assert!((rmse(&[1.0, 2.0], &[1.0, 4.0]).unwrap() - 2f64.sqrt()).abs() < 1e-15);
        assert!(rmse(&[], &[]).is_err());
    }

    #[test]
    fn kld_quadrature_equals_closed_form_for_one_component() {
        for (qm, qv, pm, pv) in [
            (0.3, 0.01, 0.5, 0.04),
            (0.0, 1.0, 0.0, 1.0),
            (2.0, 0.5, -1.0, 3.0),
        ] {
            let closed = kl_gaussian(qm, qv, pm, pv);
            let quad = kl_gaussian_mixture_quadrature(qm, qv, &Mixture::gaussian(pm, pv));
            assert!(
                (closed - quad).abs() < 1e-10 * (1.0 + closed),
                "{closed} vs {quad}"
            );
        }
        assert!(kl_gaussian(1.0, 2.0, 1.0, 2.0).abs() < 1e-15);
    }

    #[test]
    fn kld_of_a_mixture_is_positive_unless_equal() {
        let p = Mixture {
            weights: vec![0.5, 0.5],
            means: vec![0.0, 0.0],
            variances: vec![1.0, 1.0],
        };
        assert!(kl_gaussian_mixture_quadrature(0.0, 1.0, &p).abs() < 1e-10);
        let p2 = Mixture {
            weights: vec![0.5, 0.5],
            means: vec![-1.0, 1.0],
            variances: vec![0.5, 0.5],
        };
        assert!(kl_gaussian_mixture(0.0, 1.0, &p2) > 0.01);
    }

    #[test]
    fn confusion_and_rates() {
        use RiskLabel::*;
        let m = ConfusionMatrix::tally(
            &[High, High, Low, Low, High],
            &[0.7, 0.2, 0.9, 0.1, 0.6],
            0.6,
        )
        .unwrap();
        assert_eq!(
            m,
            ConfusionMatrix {
                true_high: 2,
                false_high: 1,
                false_low: 1,
                true_low: 1
            }
        );
        assert_eq!(m.recall(), Some(2.0 / 3.0));
        assert_eq!(m.precision(), Some(2.0 / 3.0));
        let none = ConfusionMatrix::tally(&[Low], &[0.1], 0.6).unwrap();
        assert_eq!(none.recall(), None);
        assert_eq!(none.precision(), None);
    }
}

//! Risk of immobility (method.md §6, eqs. 16-17): the probability that the
//! observed index reaches a threshold under the observation mixture, the
//! High/Low label, and the conditional value at risk.

use serde::{Deserialize, Serialize};

use crate::base::error::{EngineError, Result};
use crate::mixture::gaussian_mixture::Mixture;

/// eq. 16's label.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RiskLabel {
    /// `p_risk >= p_th`.
    High,
    /// Otherwise.
    Low,
}

/// eq. 17: `P(y >= y_th) = sum_i w_i (1 - Phi((y_th - m_i) / sqrt(v_i + sigma_T^2)))`
/// for the observation mixture (its variances already include sigma_T^2).
pub fn p_risk(observation: &Mixture, y_threshold: f64) -> f64 {
    observation.sf(y_threshold)
}

/// eq. 16.
pub fn label(p_risk: f64, p_threshold: f64) -> RiskLabel {
    if p_risk >= p_threshold {
        RiskLabel::High
    } else {
        RiskLabel::Low
    }
}

/// Checks a probability threshold is in [0, 1].
pub fn check_probability(name: &'static str, p: f64) -> Result<()> {
    if !(0.0..=1.0).contains(&p) {
        return Err(EngineError::InvalidParameter {
            name,
            reason: format!("must be in [0, 1], got {p}"),
        });
    }
    Ok(())
}

/// CVaR at level alpha in (0, 1): the mean of the worst (1 - alpha) share
/// of outcomes, the paper's suggested better risk measure.
pub fn cvar(observation: &Mixture, alpha: f64) -> Result<f64> {
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(EngineError::InvalidParameter {
            name: "cvar_alpha",
            reason: format!("must be in (0, 1), got {alpha}"),
        });
    }
    Ok(observation.cvar_upper(alpha))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::normal;

    #[test]
    fn p_risk_of_one_gaussian_is_one_minus_phi() {
        let g = Mixture::gaussian(0.45, 0.0144);
        let z = (0.6 - 0.45) / 0.12;
        assert!((p_risk(&g, 0.6) - (1.0 - normal::cdf(z))).abs() < 1e-15);
        // 1 - Phi(1.25) = 0.10564977366685535
        assert!((p_risk(&g, 0.6) - 0.105_649_773_666_855_35).abs() < 1e-12);
        assert_eq!(label(0.105, 0.1), RiskLabel::High);
        assert_eq!(label(0.099, 0.1), RiskLabel::Low);
    }

    #[test]
    fn cvar_is_above_the_quantile_and_refuses_bad_levels() {
        let m = Mixture {
            weights: vec![0.5, 0.5],
            means: vec![0.2, 0.7],
            variances: vec![0.01, 0.02],
        };
        let c = cvar(&m, 0.9).unwrap();
        assert!(c > m.quantile(0.9) && c > m.mean());
        assert!(cvar(&m, 1.0).is_err() && cvar(&m, 0.0).is_err());
    }
}

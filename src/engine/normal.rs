//! The standard normal distribution, accurate in the tails (erfc, not 1 - erf),
//! because risk probabilities of 1e-6 matter as much as those of 0.5.

use std::f64::consts::{PI, SQRT_2};

/// ln(2 pi).
pub const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// Standard normal CDF Phi(z).
pub fn cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / SQRT_2)
}

/// Upper tail 1 - Phi(z), computed without cancellation.
pub fn sf(z: f64) -> f64 {
    0.5 * libm::erfc(z / SQRT_2)
}

/// Standard normal density phi(z).
pub fn pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * PI).sqrt()
}

/// Log density of N(mean, variance) at y.
pub fn log_density(y: f64, mean: f64, variance: f64) -> f64 {
    let r = y - mean;
    -0.5 * (LN_2PI + variance.ln() + r * r / variance)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        assert!((cdf(0.0) - 0.5).abs() < 1e-16);
        // Phi(1.959963984540054) = 0.975 (standard table value).
        assert!((cdf(1.959_963_984_540_054) - 0.975).abs() < 1e-14);
        // 1 - Phi(6) = 9.865876450377e-10
        assert!((sf(6.0) / 9.865_876_450_376_98e-10 - 1.0).abs() < 1e-10);
        assert!((pdf(0.0) - 0.398_942_280_401_432_7).abs() < 1e-16);
        assert!((log_density(1.0, 1.0, 1.0) + 0.5 * LN_2PI).abs() < 1e-15);
    }
}

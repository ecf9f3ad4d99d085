//! The standard normal distribution, accurate in the tails (erfc, not 1 - erf),
//! because risk probabilities of 1e-6 matter as much as those of 0.5.

use std::f64::consts::SQRT_2;

use super::simd::{MulAdd, Unfused};

/// ln(2 pi).
pub const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// 1 / sqrt(2 pi), the standard normal density's constant.
pub const INV_SQRT_2PI: f64 = 0.398_942_280_401_432_7;

/// e^x. The libm crate's, not the platform's: glibc's exp measured 17x
/// slower on this project's machines, and kernels evaluate millions.
#[inline]
pub fn exp(x: f64) -> f64 {
    libm::exp(x)
}

/// In place, `v <- e^v` for every `v <= 0` (kernel exponents). Branch-free
/// so the loop vectorises: Cody-Waite reduction `x = k ln2 + r`,
/// `|r| <= ln2/2`, and a degree-12 Taylor polynomial for e^r (truncation
/// below 2e-16 relative); arguments under -708 give 0 (the true value is
/// below 1e-307, irrelevant next to any covariance).
pub fn exp_nonpositive_in_place(values: &mut [f64]) {
    exp_nonpositive::<Unfused>(values)
}

/// [`exp_nonpositive_in_place`] with its multiply-adds done by `M`.
#[inline(always)]
pub fn exp_nonpositive<M: MulAdd>(values: &mut [f64]) {
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    const INV_LN2: f64 = std::f64::consts::LOG2_E;
    // Adding 1.5 * 2^52 rounds to an integer in the low mantissa bits:
    // round-to-nearest without a call, and the integer read off the bits.
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    for v in values.iter_mut() {
        let x = v.clamp(-708.0, 0.0);
        let shifted = M::mul_add(x, INV_LN2, SHIFTER);
        let k = shifted - SHIFTER;
        let k_int = shifted.to_bits() as i64 - SHIFTER.to_bits() as i64;
        let r = M::mul_add(-k, LN2_LO, M::mul_add(-k, LN2_HI, x));
        // Horner on 1 + r + r^2/2! + ... + r^12/12!
        let mut p = 1.0 / 479_001_600.0;
        p = M::mul_add(p, r, 1.0 / 39_916_800.0);
        p = M::mul_add(p, r, 1.0 / 3_628_800.0);
        p = M::mul_add(p, r, 1.0 / 362_880.0);
        p = M::mul_add(p, r, 1.0 / 40_320.0);
        p = M::mul_add(p, r, 1.0 / 5_040.0);
        p = M::mul_add(p, r, 1.0 / 720.0);
        p = M::mul_add(p, r, 1.0 / 120.0);
        p = M::mul_add(p, r, 1.0 / 24.0);
        p = M::mul_add(p, r, 1.0 / 6.0);
        p = M::mul_add(p, r, 0.5);
        p = M::mul_add(p, r, 1.0);
        p = M::mul_add(p, r, 1.0);
        let scale = f64::from_bits(((k_int + 1023) as u64) << 52);
        *v = if *v < -708.0 { 0.0 } else { p * scale };
    }
}

/// Natural logarithm (libm, for the same reason as [`exp`]).
#[inline]
pub fn ln(x: f64) -> f64 {
    libm::log(x)
}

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
    exp(-0.5 * z * z) * INV_SQRT_2PI
}

/// Approximate standard normal quantile (Acklam's rational approximation,
/// relative error below 1.2e-9): a starting point for exact root finding.
pub fn quantile_approx(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let p = p.clamp(1e-300, 1.0 - 1e-16);
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * ln(p)).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * ln(1.0 - p)).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// Log density of N(mean, variance) at y.
pub fn log_density(y: f64, mean: f64, variance: f64) -> f64 {
    let r = y - mean;
    -0.5 * (LN_2PI + ln(variance) + r * r / variance)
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
        assert!((INV_SQRT_2PI - 1.0 / (2.0 * std::f64::consts::PI).sqrt()).abs() < 1e-17);
        assert!((log_density(1.0, 1.0, 1.0) + 0.5 * LN_2PI).abs() < 1e-15);
        let mut xs: Vec<f64> = (0..2000).map(|i| -(i as f64) * 0.37).collect();
        xs.push(-1e-300);
        xs.push(-800.0);
        let want: Vec<f64> = xs.iter().map(|&x| libm::exp(x)).collect();
        exp_nonpositive_in_place(&mut xs);
        for (got, want) in xs.iter().zip(&want) {
            assert!(
                (got - want).abs() <= 4e-16 * want + 1e-300,
                "{got} vs {want}"
            );
        }
        for p in [1e-12, 0.001, 0.02, 0.3, 0.5, 0.8, 0.99, 1.0 - 1e-9] {
            let z = quantile_approx(p);
            assert!((cdf(z) - p).abs() < 1e-8 * p.min(1.0 - p) + 1e-15, "p {p}");
        }
    }
}

//! The standard normal distribution, accurate in the tails (erfc, not 1 - erf),
//! because risk probabilities of 1e-6 matter as much as those of 0.5.

use std::f64::consts::SQRT_2;

use crate::base::simd::{MulAdd, Unfused};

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

/// `Phi(z)` given `e = exp(-z^2 / 2)`, branch-free so that a loop over it
/// vectorises: the mixture's root search already has `e` for the density,
/// and this is the CDF's share at the cost of a few multiply-adds.
///
/// W. J. Cody's rational approximations (Math. Comp. 23, 1969) for
/// `erfc(x)`, `x = |z| / sqrt(2)`, each computed and the right one picked:
/// `1 - x A(x^2) / B(x^2)` for `x <= 0.46875`, `e C(x) / D(x)` up to 4 and
/// `e (1/sqrt(pi) - P(1/x^2) / (x^2 Q(1/x^2))) / x` beyond (relative error
/// of each below 1e-16). Absolute error below 3e-16 everywhere; relative
/// error in the lower tail grows like `z^2 eps` through `e`'s rounded
/// exponent (1.3e-14 at z = -8), so [`cdf`] stays the choice where a tail
/// probability itself is the answer.
// Cody's coefficients as published, digit for digit.
#[allow(clippy::excessive_precision)]
#[inline(always)]
pub fn cdf_from_density_exp(z: f64, e: f64) -> f64 {
    const A: [f64; 5] = [
        1.857_777_061_846_031_5e-1,
        3.161_123_743_870_565_6,
        1.138_641_541_510_501_6e2,
        3.774_852_376_853_020_2e2,
        3.209_377_589_138_469_5e3,
    ];
    const B: [f64; 4] = [
        2.360_129_095_234_412e1,
        2.440_246_379_344_441_7e2,
        1.282_616_526_077_372_3e3,
        2.844_236_833_439_170_6e3,
    ];
    const C: [f64; 9] = [
        2.153_115_354_744_038_5e-8,
        5.641_884_969_886_701e-1,
        8.883_149_794_388_376,
        6.611_919_063_714_163e1,
        2.986_351_381_974_001_3e2,
        8.819_522_212_417_691e2,
        1.712_047_612_634_070_6e3,
        2.051_078_377_826_071_5e3,
        1.230_339_354_797_997_3e3,
    ];
    const D: [f64; 8] = [
        1.574_492_611_070_983_5e1,
        1.176_939_508_913_125e2,
        5.371_811_018_620_099e2,
        1.621_389_574_566_690_2e3,
        3.290_799_235_733_459_6e3,
        4.362_619_090_143_247e3,
        3.439_367_674_143_721_6e3,
        1.230_339_354_803_749_4e3,
    ];
    const P: [f64; 6] = [
        1.631_538_713_730_209_8e-2,
        3.053_266_349_612_323_4e-1,
        3.603_448_999_498_044_4e-1,
        1.257_817_261_112_292_5e-1,
        1.608_378_514_874_227_7e-2,
        6.587_491_615_298_378e-4,
    ];
    const Q: [f64; 5] = [
        2.568_520_192_289_822,
        1.872_952_849_923_467_3,
        5.279_051_029_514_284e-1,
        6.051_834_131_244_132e-2,
        2.335_204_976_268_692e-3,
    ];
    const INV_SQRT_PI: f64 = 0.564_189_583_547_756_3;
    let x = z.abs() * std::f64::consts::FRAC_1_SQRT_2;
    let x2 = x * x;
    let small = 1.0 - x * horner(&A[1..], x2, A[0]) / horner(&B, x2, 1.0);
    let middle = e * horner(&C[1..], x, C[0]) / horner(&D, x, 1.0);
    let inv_x2 = 1.0 / x2.max(16.0);
    let far_ratio = inv_x2 * horner(&P[1..], inv_x2, P[0]) / horner(&Q, inv_x2, 1.0);
    let far = e * (INV_SQRT_PI - far_ratio) / x.max(4.0);
    let erfc = if x <= 0.468_75 {
        small
    } else if x <= 4.0 {
        middle
    } else {
        far
    };
    let lower = 0.5 * erfc;
    if z < 0.0 { lower } else { 1.0 - lower }
}

/// `lead t^n + c_0 t^(n-1) + ... + c_(n-1)` by Horner's rule (`lead` 1
/// where Cody's polynomials have no leading coefficient).
#[inline(always)]
fn horner(c: &[f64], t: f64, lead: f64) -> f64 {
    let mut acc = lead;
    for &k in c {
        acc = acc * t + k;
    }
    acc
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

    /// The branch-free CDF against libm's erfc on a dense grid over every
    /// one of its three pieces and both signs: absolute error below 3e-16,
    /// and relative error in the lower tail within the `z^2 eps` its
    /// documentation allows.
    #[test]
    fn the_branch_free_cdf_matches_erfc() {
        let mut worst_abs: f64 = 0.0;
        for i in 0..=160_000 {
            let z = -40.0 + i as f64 * 5e-4;
            let mut e = [-0.5 * z * z];
            exp_nonpositive_in_place(&mut e);
            let got = cdf_from_density_exp(z, e[0]);
            let want = cdf(z);
            worst_abs = worst_abs.max((got - want).abs());
            if z < 0.0 && want > 1e-300 {
                let allowed = 1e-15 + 4e-16 * z * z;
                assert!(
                    ((got - want) / want).abs() <= allowed,
                    "z {z}: {got} vs {want}"
                );
            }
        }
        assert!(worst_abs < 3e-16, "worst absolute error {worst_abs:e}");
    }
}

//! A small seeded generator (SplitMix64). Kept in-tree so that a seed gives
//! the same search on every platform and every crate version, forever: a
//! model's recorded seed must reproduce it.

/// Deterministic pseudo-random generator.
#[derive(Debug, Clone)]
pub struct SeededRng {
    state: u64,
}

impl SeededRng {
    /// A generator whose whole sequence is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal draw (Box-Muller; one of the pair is discarded to keep
    /// the generator stateless beyond its counter). Its sequence is fixed:
    /// generated data (the demo library) depend on it.
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    /// Standard normal draw by the ziggurat method (Marsaglia and Tsang
    /// 2000, 128 layers; method.md §11.3), for Monte Carlo: exact, and
    /// about 98.8% of draws cost one multiplication and a comparison
    /// instead of a logarithm and a cosine. The layer comes from other bits
    /// of the word than the position within it, which avoids the
    /// original's correlation between the two.
    pub fn ziggurat_normal(&mut self) -> f64 {
        let z = ziggurat();
        loop {
            let u = self.next_u64();
            let hz = f64::from(u as u32 as i32);
            let layer = ((u >> 32) & 127) as usize;
            let x = hz * z.w[layer];
            if hz.abs() < z.k[layer] {
                return x;
            }
            if layer == 0 {
                // The tail beyond R (Marsaglia 1964).
                loop {
                    let t = -(1.0 - self.uniform()).ln() / ZIGGURAT_R;
                    let y = -(1.0 - self.uniform()).ln();
                    if 2.0 * y >= t * t {
                        return if hz > 0.0 {
                            ZIGGURAT_R + t
                        } else {
                            -ZIGGURAT_R - t
                        };
                    }
                }
            }
            // The wedge between the layer's rectangle and the density.
            let fx = z.f[layer] + self.uniform() * (z.f[layer - 1] - z.f[layer]);
            if fx < (-0.5 * x * x).exp() {
                return x;
            }
        }
    }

    /// An independent stream derived from this seed and a label, so parallel
    /// workers draw reproducibly whatever their scheduling.
    pub fn fork(seed: u64, stream: u64) -> Self {
        let mut base = Self::new(seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03));
        base.next_u64();
        base
    }
}

/// The ziggurat's base: its rightmost layer's edge and each layer's area.
const ZIGGURAT_R: f64 = 3.442_619_855_899;
const ZIGGURAT_AREA: f64 = 9.912_563_035_262_17e-3;

/// The ziggurat's tables: per layer, the bound `k` on a 32-bit draw that
/// lands inside its rectangle, the scale `w` from a draw to x, and the
/// density `f` at its edge.
struct Ziggurat {
    k: [f64; 128],
    w: [f64; 128],
    f: [f64; 128],
}

fn ziggurat() -> &'static Ziggurat {
    static TABLES: std::sync::OnceLock<Ziggurat> = std::sync::OnceLock::new();
    TABLES.get_or_init(|| {
        let m = 2f64.powi(31);
        let mut z = Ziggurat {
            k: [0.0; 128],
            w: [0.0; 128],
            f: [0.0; 128],
        };
        let mut d = ZIGGURAT_R;
        let mut t = d;
        let q = ZIGGURAT_AREA / (-0.5 * d * d).exp();
        z.k[0] = (d / q) * m;
        z.k[1] = 0.0;
        z.w[0] = q / m;
        z.w[127] = d / m;
        z.f[0] = 1.0;
        z.f[127] = (-0.5 * d * d).exp();
        for i in (1..127).rev() {
            d = (-2.0 * (ZIGGURAT_AREA / d + (-0.5 * d * d).exp()).ln()).sqrt();
            z.k[i + 1] = (d / t) * m;
            t = d;
            z.f[i] = (-0.5 * d * d).exp();
            z.w[i] = d / m;
        }
        z
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_sequence_and_uniform_mean_near_half() {
        let mut a = SeededRng::new(42);
        let mut b = SeededRng::new(42);
        let xs: Vec<f64> = (0..10_000).map(|_| a.uniform()).collect();
        let ys: Vec<f64> = (0..10_000).map(|_| b.uniform()).collect();
        assert_eq!(xs, ys);
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        assert!((mean - 0.5).abs() < 0.01, "mean {mean}");
        assert!(xs.iter().all(|x| (0.0..1.0).contains(x)));
    }

    /// The standard normal CDF, for the test's comparison (Abramowitz and
    /// Stegun 7.1.26 via erf, |error| < 1.5e-7).
    fn phi(x: f64) -> f64 {
        let t = 1.0 / (1.0 + 0.327_591_1 * x.abs() / std::f64::consts::SQRT_2);
        let poly = t
            * (0.254_829_592
                + t * (-0.284_496_736
                    + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
        let erf = 1.0 - poly * (-(x * x) / 2.0).exp();
        if x >= 0.0 {
            0.5 * (1.0 + erf)
        } else {
            0.5 * (1.0 - erf)
        }
    }

    #[test]
    fn ziggurat_draws_follow_the_normal_distribution_into_its_tails() {
        // Kolmogorov-Smirnov against the CDF: at 200,000 draws the 1%
        // critical value is 1.63 / sqrt(n) = 0.0036.
        let n = 200_000;
        let mut r = SeededRng::new(11);
        let mut xs: Vec<f64> = (0..n).map(|_| r.ziggurat_normal()).collect();
        xs.sort_by(f64::total_cmp);
        let d = xs
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                let c = phi(x);
                (c - i as f64 / n as f64)
                    .abs()
                    .max(((i + 1) as f64 / n as f64 - c).abs())
            })
            .fold(0.0, f64::max);
        assert!(d < 0.0036, "KS distance {d}");
        // Beyond the base layer's edge (3.44) and beyond 4: 5.8e-4 and
        // 6.3e-5 of the draws, each side together, to sampling error.
        let beyond = |a: f64| xs.iter().filter(|x| x.abs() > a).count() as f64 / n as f64;
        assert!(
            (beyond(ZIGGURAT_R) - 5.76e-4).abs() < 1.5e-4,
            "{}",
            beyond(ZIGGURAT_R)
        );
        assert!((beyond(4.0) - 6.33e-5).abs() < 5e-5, "{}", beyond(4.0));
        assert!(
            xs[0] < -ZIGGURAT_R && xs[n - 1] > ZIGGURAT_R,
            "both tails drawn"
        );
    }

    #[test]
    fn the_tables_tile_the_density() {
        // Each layer's rectangle has the same area: width x height.
        let z = ziggurat();
        let m = 2f64.powi(31);
        for i in 1..127 {
            // Layer i + 1 spans heights f[i + 1] to f[i], out to x[i + 1].
            let area = z.w[i + 1] * m * (z.f[i] - z.f[i + 1]);
            assert!((area - ZIGGURAT_AREA).abs() < 1e-9, "layer {i}: {area}");
        }
    }

    #[test]
    fn normal_draws_have_unit_variance() {
        let mut r = SeededRng::new(7);
        let xs: Vec<f64> = (0..20_000).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.04,
            "{mean} {var}"
        );
    }
}

//! The joint predictive at several points (method.md §11.1). A point query
//! needs each component's marginal Gaussian; a route needs how the
//! components' errors at nearby slopes move together, so each component
//! here is a Gaussian over all the points at once, and the mixture is over
//! models, one draw of the component serving every point.

use faer::Mat;

use crate::base::rng::SeededRng;

/// One component's latent function at n points, with the noise an
/// observation adds at each (physical units).
#[derive(Debug, Clone, PartialEq)]
pub struct JointGaussian {
    /// Latent means.
    pub mean: Vec<f64>,
    /// Latent covariance (n x n, symmetric positive semi-definite).
    pub latent_covariance: Mat<f64>,
    /// Variance an observation adds, independently, at each point.
    pub noise_variance: Vec<f64>,
}

impl JointGaussian {
    /// A joint Gaussian; the covariance is symmetrised (the two triangles
    /// of a computed covariance differ by rounding).
    pub fn new(mean: Vec<f64>, mut latent_covariance: Mat<f64>, noise_variance: Vec<f64>) -> Self {
        let n = latent_covariance.nrows();
        for j in 0..n {
            for i in 0..j {
                let v = 0.5 * (latent_covariance[(i, j)] + latent_covariance[(j, i)]);
                latent_covariance[(i, j)] = v;
                latent_covariance[(j, i)] = v;
            }
        }
        Self {
            mean,
            latent_covariance,
            noise_variance,
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.mean.len()
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.mean.is_empty()
    }

    /// The marginal variance at point i, latent or of an observation.
    pub fn variance(&self, i: usize, observed: bool) -> f64 {
        let latent = self.latent_covariance[(i, i)].max(0.0);
        if observed {
            latent + self.noise_variance[i]
        } else {
            latent
        }
    }
}

/// Draws of one joint Gaussian: `f = m + F z + r .* e`, with `F` (n x k)
/// from a pivoted Cholesky factorisation of the covariance stopped once
/// every residual variance is below [`RESIDUAL_TOLERANCE`] of the largest
/// variance, and `r^2` the residual variances above that floor, drawn
/// independently. The marginal variances are exact to within the floor; a
/// covariance between two points is off by at most `r_a r_b` plus it. A smooth kernel's covariance at many points has
/// few significant directions, so a draw costs O(n k), not O(n^2).
#[derive(Debug, Clone)]
pub struct JointSampler {
    mean: Vec<f64>,
    /// `F` by rows: point i's loadings at `i * rank ..`.
    loadings: Vec<f64>,
    rank: usize,
    residual_sd: Vec<f64>,
    noise_sd: Vec<f64>,
}

/// Residual variance, relative to the largest marginal variance, below
/// which the pivoted factorisation stops.
pub const RESIDUAL_TOLERANCE: f64 = 1e-10;

impl JointSampler {
    /// The sampler of `g`.
    pub fn new(g: &JointGaussian) -> Self {
        let n = g.len();
        let k = &g.latent_covariance;
        let mut residual: Vec<f64> = (0..n).map(|i| k[(i, i)].max(0.0)).collect();
        let largest = residual.iter().copied().fold(0.0, f64::max);
        let floor = RESIDUAL_TOLERANCE * largest;
        let mut columns: Vec<Vec<f64>> = Vec::new();
        let mut used = vec![false; n];
        while columns.len() < n {
            let Some(pivot) = (0..n)
                .filter(|&i| !used[i])
                .max_by(|&a, &b| residual[a].total_cmp(&residual[b]))
            else {
                break;
            };
            if residual[pivot] <= floor {
                break;
            }
            let d = residual[pivot].sqrt();
            let column: Vec<f64> = (0..n)
                .map(|i| {
                    if used[i] {
                        return 0.0;
                    }
                    if i == pivot {
                        return d;
                    }
                    let explained: f64 = columns.iter().map(|c| c[i] * c[pivot]).sum();
                    (k[(i, pivot)] - explained) / d
                })
                .collect();
            used[pivot] = true;
            for i in 0..n {
                residual[i] = if used[i] {
                    0.0
                } else {
                    (residual[i] - column[i] * column[i]).max(0.0)
                };
            }
            columns.push(column);
        }
        // What is left below the floor is rounding or negligible; drawing
        // it would only spend random numbers.
        for r in &mut residual {
            if *r <= floor {
                *r = 0.0;
            }
        }
        let rank = columns.len();
        let loadings = (0..n)
            .flat_map(|i| columns.iter().map(move |c| c[i]))
            .collect();
        Self {
            mean: g.mean.clone(),
            loadings,
            rank,
            residual_sd: residual.iter().map(|r| r.sqrt()).collect(),
            noise_sd: g.noise_variance.iter().map(|v| v.max(0.0).sqrt()).collect(),
        }
    }

    /// Directions kept.
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// One draw at every point into `out`: latent, or with each point's
    /// observation noise when `observed`.
    pub fn draw(&self, rng: &mut SeededRng, observed: bool, z: &mut Vec<f64>, out: &mut [f64]) {
        z.clear();
        z.extend((0..self.rank).map(|_| rng.ziggurat_normal()));
        for (i, o) in out.iter_mut().enumerate() {
            let row = &self.loadings[i * self.rank..(i + 1) * self.rank];
            let shared: f64 = row.iter().zip(z.iter()).map(|(a, b)| a * b).sum();
            let mut v = self.mean[i] + shared;
            if self.residual_sd[i] > 0.0 {
                v += self.residual_sd[i] * rng.ziggurat_normal();
            }
            if observed && self.noise_sd[i] > 0.0 {
                v += self.noise_sd[i] * rng.ziggurat_normal();
            }
            *o = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn se_covariance(x: &[f64], variance: f64, length: f64) -> Mat<f64> {
        Mat::from_fn(x.len(), x.len(), |i, j| {
            variance * (-(x[i] - x[j]).powi(2) / (2.0 * length * length)).exp()
        })
    }

    /// The sampler's draws have the covariance they were made from: the
    /// sample covariance of 40,000 draws at 30 points of an SE covariance
    /// is within 4 standard errors of every entry, and the factor keeps
    /// fewer directions than points.
    #[test]
    fn draws_have_the_joint_covariance() {
        let x: Vec<f64> = (0..30).map(|i| i as f64 * 0.7).collect();
        let cov = se_covariance(&x, 2.0, 3.0);
        let g = JointGaussian::new(vec![1.0; 30], cov.clone(), vec![0.0; 30]);
        let sampler = JointSampler::new(&g);
        assert!(sampler.rank() <= 22, "rank {}", sampler.rank());
        let n = 40_000;
        let mut rng = SeededRng::new(3);
        let mut z = Vec::new();
        let mut out = vec![0.0; 30];
        let mut sum = vec![0.0; 30];
        let mut prod = vec![0.0; 900];
        for _ in 0..n {
            sampler.draw(&mut rng, false, &mut z, &mut out);
            for i in 0..30 {
                sum[i] += out[i];
                for j in 0..30 {
                    prod[i * 30 + j] += (out[i] - 1.0) * (out[j] - 1.0);
                }
            }
        }
        for i in 0..30 {
            assert!((sum[i] / n as f64 - 1.0).abs() < 4.0 * (2.0 / n as f64).sqrt());
            for j in 0..30 {
                let got = prod[i * 30 + j] / n as f64;
                let want = cov[(i, j)];
                // Var of a product of two N(0, 2) with correlation rho:
                // 4 (1 + rho^2).
                let se = (4.0 * (1.0 + (want / 2.0).powi(2)) / n as f64).sqrt();
                assert!((got - want).abs() < 4.0 * se, "({i}, {j}): {got} vs {want}");
            }
        }
    }

    /// Identical points give one direction and identical draws; the
    /// residual carries the variance of a point the factor stops before.
    #[test]
    fn identical_points_draw_identically_and_marginals_are_exact() {
        let cov = se_covariance(&[5.0, 5.0, 5.0], 0.3, 2.0);
        let g = JointGaussian::new(vec![0.2; 3], cov, vec![0.01; 3]);
        let sampler = JointSampler::new(&g);
        assert_eq!(sampler.rank(), 1);
        let mut rng = SeededRng::new(1);
        let mut z = Vec::new();
        let mut out = vec![0.0; 3];
        sampler.draw(&mut rng, false, &mut z, &mut out);
        // One direction: the same draw to the rounding of its factor's
        // entries.
        assert!(
            (out[0] - out[1]).abs() < 1e-12 && (out[1] - out[2]).abs() < 1e-12,
            "{out:?}"
        );
        sampler.draw(&mut rng, true, &mut z, &mut out);
        assert_ne!(out[0], out[1], "observation noise is independent per point");
        for i in 0..3 {
            assert!((g.variance(i, true) - 0.31).abs() < 1e-15);
        }
    }
}

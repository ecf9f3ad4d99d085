//! Gaussian process regression with fixed hyperparameters (method.md §2,
//! eqs. 5-6), in normalised output units internally and physical units at
//! the boundary.

use faer::{Mat, MatRef};

use super::data::{Dataset, Normalization, validate_queries};
use super::error::{EngineError, Result};
use super::kernel::{CovarianceFunction, Kernel, KernelKind};
use super::linalg::{Cholesky, column_sq_norms, dot, mat_t_vec};
use super::normal::LN_2PI;

/// Predictive distribution at a batch of points, each a Gaussian.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianPrediction {
    /// Predictive mean.
    pub mean: Vec<f64>,
    /// Variance of the latent function f.
    pub latent_variance: Vec<f64>,
    /// Variance of an observation y = f + noise.
    pub variance: Vec<f64>,
}

/// A GP conditioned on its training data, hyperparameters fixed.
#[derive(Debug, Clone)]
pub struct GpModel {
    kernel: Kernel,
    noise_variance: f64,
    normalization: Normalization,
    data: Dataset,
    chol: Cholesky,
    alpha: Vec<f64>,
}

impl GpModel {
    /// Conditions a GP with `kernel` and noise variance `noise_variance`
    /// (both in normalised units) on `data`, normalised by `normalization`.
    pub fn new(
        data: Dataset,
        kernel: Kernel,
        noise_variance: f64,
        normalization: Normalization,
    ) -> Result<Self> {
        kernel.validate(data.dim())?;
        normalization.validate()?;
        if !(noise_variance.is_finite() && noise_variance > 0.0) {
            return Err(EngineError::InvalidParameter {
                name: "noise_variance",
                reason: format!("must be positive and finite, got {noise_variance}"),
            });
        }
        let y: Vec<f64> = data.y().iter().map(|&v| normalization.forward(v)).collect();
        let chol = factor_gram(&kernel, data.x(), noise_variance)?;
        // eq. 5: alpha = (K_XX + s2 I)^-1 y~
        let alpha = chol.solve_vec(&y);
        Ok(Self {
            kernel,
            noise_variance,
            normalization,
            data,
            chol,
            alpha,
        })
    }

    /// Kernel hyperparameters (normalised units).
    pub fn kernel(&self) -> &Kernel {
        &self.kernel
    }

    /// Noise variance s2 (normalised units).
    pub fn noise_variance(&self) -> f64 {
        self.noise_variance
    }

    /// Output normalisation.
    pub fn normalization(&self) -> Normalization {
        self.normalization
    }

    /// Training data (physical units).
    pub fn data(&self) -> &Dataset {
        &self.data
    }

    /// Cholesky factor of K_XX + s2 I.
    pub fn cholesky(&self) -> &Cholesky {
        &self.chol
    }

    /// (K_XX + s2 I)^-1 y~.
    pub fn alpha(&self) -> &[f64] {
        &self.alpha
    }

    /// Normalised training outputs.
    pub fn y_normalised(&self) -> Vec<f64> {
        self.data
            .y()
            .iter()
            .map(|&v| self.normalization.forward(v))
            .collect()
    }

    /// Log marginal likelihood of the normalised outputs:
    /// `-1/2 y~^T alpha - 1/2 log|K + s2 I| - n/2 log 2 pi`.
    pub fn log_marginal_likelihood(&self) -> f64 {
        let y = self.y_normalised();
        -0.5 * dot(&y, &self.alpha) - 0.5 * self.chol.log_det() - 0.5 * y.len() as f64 * LN_2PI
    }

    /// Latent mean and variance in normalised units (eqs. 5-6), batched:
    /// one triangular solve with a column per query point.
    pub fn predict_normalised(&self, x: MatRef<'_, f64>) -> Result<(Vec<f64>, Vec<f64>)> {
        validate_queries(x, self.data.dim())?;
        let k_xq = self.kernel.cross(self.data.x(), x);
        let mean = mat_t_vec(k_xq.as_ref(), &self.alpha);
        let v = self.chol.lower_solve(k_xq.as_ref());
        let reduction = column_sq_norms(v.as_ref());
        let var = self
            .kernel
            .diag(x)
            .iter()
            .zip(&reduction)
            .map(|(k, r)| (k - r).max(0.0))
            .collect();
        Ok((mean, var))
    }

    /// Predictive distribution in physical units.
    pub fn predict(&self, x: MatRef<'_, f64>) -> Result<GaussianPrediction> {
        let (mean, var) = self.predict_normalised(x)?;
        let n = self.normalization;
        Ok(GaussianPrediction {
            mean: mean.iter().map(|&m| n.back(m)).collect(),
            latent_variance: var.iter().map(|&v| n.back_variance(v)).collect(),
            variance: var
                .iter()
                .map(|&v| n.back_variance(v + self.noise_variance))
                .collect(),
        })
    }
}

/// Cholesky of `K(X, X) + noise I`.
pub fn factor_gram(kernel: &Kernel, x: MatRef<'_, f64>, noise: f64) -> Result<Cholesky> {
    let mut k = kernel.gram(x);
    for i in 0..k.nrows() {
        k[(i, i)] += noise;
    }
    Cholesky::factor(k.as_ref())
}

/// Log marginal likelihood of normalised outputs `y` and its gradient with
/// respect to the log hyperparameters `[kernel params..., log s2]`.
/// Gradient: `1/2 tr((alpha alpha^T - K^-1) dK/dtheta)` (Rasmussen &
/// Williams eq. 5.9).
pub fn lml_with_gradient(
    kind: KernelKind,
    x: MatRef<'_, f64>,
    y: &[f64],
    log_params: &[f64],
) -> Result<(f64, Vec<f64>)> {
    let d = x.ncols();
    let np = kind.n_params(d);
    let kernel = Kernel::from_log_params(kind, d, &log_params[..np]);
    let noise = log_params[np].exp();
    let k = kernel.gram(x);
    let mut gram = k.clone();
    for i in 0..gram.nrows() {
        gram[(i, i)] += noise;
    }
    let chol = Cholesky::factor(gram.as_ref())?;
    let alpha = chol.solve_vec(y);
    let n = y.len();
    let lml = -0.5 * dot(y, &alpha) - 0.5 * chol.log_det() - 0.5 * n as f64 * LN_2PI;
    let k_inv = chol.inverse_entries();
    let q = Mat::from_fn(n, n, |i, j| alpha[i] * alpha[j] - k_inv[(i, j)]);
    let mut grad: Vec<f64> = kernel
        .contract_gradient(x, k.as_ref(), q.as_ref())
        .into_iter()
        .map(|g| 0.5 * g)
        .collect();
    // dK/dlog s2 = s2 I
    grad.push(0.5 * noise * (0..n).map(|i| q[(i, i)]).sum::<f64>());
    if !lml.is_finite() || grad.iter().any(|g| !g.is_finite()) {
        return Err(EngineError::Optimisation {
            reason: "non-finite log marginal likelihood".into(),
        });
    }
    Ok((lml, grad))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::kernel::SquaredExponential;

    fn toy() -> Dataset {
        let rows: Vec<Vec<f64>> = (0..12).map(|i| vec![i as f64 * 2.0]).collect();
        let y: Vec<f64> = rows
            .iter()
            .map(|r| (r[0] / 8.0).sin() + 0.05 * r[0])
            .collect();
        Dataset::new(&rows, &y).unwrap()
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let data = toy();
        let norm = Normalization::of(data.y(), "y").unwrap();
        let y: Vec<f64> = data.y().iter().map(|&v| norm.forward(v)).collect();
        for (kind, p) in [
            (KernelKind::SquaredExponential, vec![0.3, -3.0, -2.0]),
            (KernelKind::Linear, vec![-1.0, -4.0, -1.5]),
        ] {
            let (_, g) = lml_with_gradient(kind, data.x(), &y, &p).unwrap();
            for j in 0..p.len() {
                let h = 1e-5;
                let mut up = p.clone();
                up[j] += h;
                let mut dn = p.clone();
                dn[j] -= h;
                let fd = (lml_with_gradient(kind, data.x(), &y, &up).unwrap().0
                    - lml_with_gradient(kind, data.x(), &y, &dn).unwrap().0)
                    / (2.0 * h);
                assert!(
                    (fd - g[j]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "{kind:?} {j}: {fd} {}",
                    g[j]
                );
            }
        }
    }

    #[test]
    fn interpolates_training_points_with_small_noise() {
        let data = toy();
        let norm = Normalization::of(data.y(), "y").unwrap();
        let kernel = Kernel::SquaredExponential(SquaredExponential {
            a1: 1.0,
            a2: vec![0.02],
        });
        let gp = GpModel::new(data.clone(), kernel, 1e-8, norm).unwrap();
        let p = gp.predict(data.x()).unwrap();
        for (m, y) in p.mean.iter().zip(data.y()) {
            assert!((m - y).abs() < 1e-5);
        }
        assert!(p.latent_variance.iter().all(|v| *v < 1e-6));
        assert!(
            p.variance
                .iter()
                .zip(&p.latent_variance)
                .all(|(o, l)| o > l)
        );
    }
}

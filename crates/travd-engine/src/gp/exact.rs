//! Gaussian process regression with fixed hyperparameters (method.md §2,
//! eqs. 5-6), in normalised output units internally and physical units at
//! the boundary.

use std::sync::OnceLock;

use faer::{Mat, MatRef, Side};

use crate::base::data::{Dataset, Normalization, validate_queries};
use crate::base::error::{EngineError, Result};
use crate::base::linalg::{Cholesky, a_b, at_b, column_sq_norms, dot, mat_t_vec};
use crate::base::normal::LN_2PI;
use crate::base::support::InputBox;
use crate::gp::joint::JointGaussian;
use crate::gp::noise_growth::NoiseGrowth;
use crate::gp::sparse::SparsePosterior;
use crate::kernels::covariance::CovarianceFunction;
use crate::kernels::kernel::{Kernel, KernelKind};
use crate::kernels::point_basis::PointBasis;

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

/// A GP conditioned on its training data, hyperparameters fixed: exactly
/// (the data and the Cholesky factor of eq. 5) or sparsely (a summary of the
/// data over m basis functions, §9).
#[derive(Debug, Clone)]
pub struct GpModel {
    kernel: Kernel,
    noise_variance: f64,
    normalization: Normalization,
    dim: usize,
    posterior: Posterior,
    /// How the noise grows with the inputs (§10.2): read by the targets
    /// this GP is a source to; its own predictions keep `noise_variance`.
    noise_growth: NoiseGrowth,
    /// The query path's factor `R` (method.md §8.1), made on first use.
    query_factor: OnceLock<Mat<f64>>,
    /// The box of the measured inputs (§12); `None` when unknown.
    support: Option<InputBox>,
}

/// The truncation tolerance of the query factor (method.md §8.1): the
/// dropped eigendirections change `Q(z, z')` by at most this times
/// `sqrt(k(z, z) k(z', z'))`.
pub const QUERY_TOLERANCE: f64 = 1e-13;

/// What a [`GpModel`] is conditioned on.
#[derive(Debug, Clone, Copy)]
pub enum Conditioning<'a> {
    /// Every training sample (physical units).
    Exact(&'a Dataset),
    /// A sparse posterior over m basis functions.
    Sparse(&'a SparsePosterior),
}

#[derive(Debug, Clone)]
enum Posterior {
    Exact {
        data: Dataset,
        chol: Cholesky,
        alpha: Vec<f64>,
    },
    Sparse(SparsePosterior),
}

fn check_noise(noise_variance: f64) -> Result<()> {
    if !(noise_variance.is_finite() && noise_variance > 0.0) {
        return Err(EngineError::InvalidParameter {
            name: "noise_variance",
            reason: format!("must be positive and finite, got {noise_variance}"),
        });
    }
    Ok(())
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
        check_noise(noise_variance)?;
        let y: Vec<f64> = data.y().iter().map(|&v| normalization.forward(v)).collect();
        let chol = factor_gram(&kernel, data.x(), noise_variance)?;
        // eq. 5: alpha = (K_XX + s2 I)^-1 y~
        let alpha = chol.solve_vec(&y);
        Ok(Self {
            kernel,
            noise_variance,
            normalization,
            dim: data.dim(),
            support: InputBox::of_measured(&data),
            posterior: Posterior::Exact { data, chol, alpha },
            noise_growth: NoiseGrowth::none(),
            query_factor: OnceLock::new(),
        })
    }

    /// A sparse GP (§9) on `dim` features from its conditioned posterior.
    pub fn sparse(
        kernel: Kernel,
        noise_variance: f64,
        normalization: Normalization,
        dim: usize,
        posterior: SparsePosterior,
    ) -> Result<Self> {
        kernel.validate(dim)?;
        normalization.validate()?;
        check_noise(noise_variance)?;
        posterior.basis().validate(&kernel, dim)?;
        Ok(Self {
            kernel,
            noise_variance,
            normalization,
            dim,
            posterior: Posterior::Sparse(posterior),
            noise_growth: NoiseGrowth::none(),
            query_factor: OnceLock::new(),
            support: None,
        })
    }

    /// The same GP with `support` as the box of its measured inputs: a
    /// sparse GP keeps no data to take it from (§12).
    pub fn with_support(mut self, support: Option<InputBox>) -> Self {
        self.support = support;
        self
    }

    /// The box of the measured inputs it was conditioned on (§12), if known.
    pub fn support(&self) -> Option<&InputBox> {
        self.support.as_ref()
    }

    /// The same GP with its noise growing as `growth` says (§10.2).
    pub fn with_noise_growth(mut self, growth: NoiseGrowth) -> Self {
        self.noise_growth = growth;
        self
    }

    /// How the noise grows with the inputs (§10.2).
    pub fn noise_growth(&self) -> &NoiseGrowth {
        &self.noise_growth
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

    /// Number of features.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Training data (physical units) of an exact GP; a sparse one keeps
    /// only its summary.
    pub fn data(&self) -> Option<&Dataset> {
        match &self.posterior {
            Posterior::Exact { data, .. } => Some(data),
            Posterior::Sparse(_) => None,
        }
    }

    /// What the GP is conditioned on: its training set, or its sparse
    /// posterior.
    pub fn conditioning(&self) -> Conditioning<'_> {
        match &self.posterior {
            Posterior::Exact { data, .. } => Conditioning::Exact(data),
            Posterior::Sparse(p) => Conditioning::Sparse(p),
        }
    }

    /// The sparse posterior, if the GP is sparse.
    pub fn sparse_posterior(&self) -> Option<&SparsePosterior> {
        match &self.posterior {
            Posterior::Exact { .. } => None,
            Posterior::Sparse(p) => Some(p),
        }
    }

    /// Samples the GP is conditioned on.
    pub fn n_training(&self) -> usize {
        match &self.posterior {
            Posterior::Exact { data, .. } => data.len(),
            Posterior::Sparse(p) => p.summary().n,
        }
    }

    /// Jitter the factorisation needed (0 if none).
    pub fn jitter(&self) -> f64 {
        match &self.posterior {
            Posterior::Exact { chol, .. } => chol.jitter(),
            Posterior::Sparse(p) => p.jitter(),
        }
    }

    /// The basis the posterior is expressed in, evaluated at `z`: `K(X_S, z)`
    /// for an exact GP, `psi(z)` for a sparse one (one column per point).
    pub fn basis_features(&self, z: MatRef<'_, f64>) -> Mat<f64> {
        match &self.posterior {
            Posterior::Exact { data, .. } => self.kernel.cross(data.x(), z),
            Posterior::Sparse(p) => p.basis().features(&self.kernel, z),
        }
    }

    /// [`Self::basis_features`] one point at a time (the query path's form).
    pub fn point_basis(&self) -> PointBasis {
        match &self.posterior {
            Posterior::Exact { data, .. } => PointBasis::kernel_against(&self.kernel, data.x()),
            Posterior::Sparse(p) => p.basis().point_basis(&self.kernel, self.dim),
        }
    }

    /// Weights of the posterior mean over the basis: `mu_S(z) =
    /// features(z)^T weights` (alpha for an exact GP, w for a sparse one).
    pub fn mean_weights(&self) -> &[f64] {
        match &self.posterior {
            Posterior::Exact { alpha, .. } => alpha,
            Posterior::Sparse(p) => p.weights(),
        }
    }

    /// `V_Z` from `features(Z)`, such that the covariance the source data
    /// explain is `Q(Z, Z') = V_Z^T V_Z'` (§8: `L^-1 K_SZ`; §9: `T psi(Z)`).
    pub fn project(&self, features: MatRef<'_, f64>) -> Mat<f64> {
        match &self.posterior {
            Posterior::Exact { chol, .. } => chol.lower_solve(features),
            Posterior::Sparse(p) => a_b(p.projection(), features),
        }
    }

    /// `R` (r x basis size) with `Q(z, z') = (R psi(z))^T (R psi(z'))`, the
    /// query path's form of [`Self::project`] (method.md §8.1). A sparse
    /// GP's is its `T`, exactly. An exact GP's comes from the eigenvectors
    /// of `K_SS`: `R = D^-1/2 U^T` over the directions kept, the ones whose
    /// share `l_i / (l_i + s2)` of the data's explanation is not among the
    /// smallest summing to [`QUERY_TOLERANCE`]; with a smooth kernel that
    /// is far fewer than n_S rows, so a query costs O(r n_S), not
    /// O(n_S^2). Made once per source and kept.
    pub fn query_factor(&self) -> Result<&Mat<f64>> {
        if let Some(r) = self.query_factor.get() {
            return Ok(r);
        }
        let r = match &self.posterior {
            Posterior::Exact { data, chol, .. } => {
                truncated_inverse_root(&self.kernel, data.x(), self.noise_variance + chol.jitter())?
            }
            Posterior::Sparse(p) => {
                // Row i of T carries e_i / (1 + e_i) of Q, and the rest of
                // each row is bounded by the prior (|L^-1 psi(z)|^2 <= k(z, z)).
                let shares: Vec<f64> = p.eigenvalues().iter().map(|e| e / (1.0 + e)).collect();
                let kept = kept_directions(&shares);
                let t = p.projection();
                Mat::from_fn(kept.len(), t.ncols(), |r, j| t[(kept[r], j)])
            }
        };
        Ok(self.query_factor.get_or_init(|| r))
    }

    /// A sparse GP with more samples (physical outputs `y`): their summary
    /// is added to the old one at the same hyperparameters and
    /// normalisation (§9.4), in O(k m^2 + m^3). An exact GP refuses: its
    /// update is a refit.
    pub fn with_appended(&self, x: MatRef<'_, f64>, y: &[f64], threads: usize) -> Result<Self> {
        let Posterior::Sparse(p) = &self.posterior else {
            return Err(EngineError::InvalidParameter {
                name: "source",
                reason: "only a sparse GP is updated in place; refit an exact one".into(),
            });
        };
        validate_queries(x, self.dim)?;
        let y: Vec<f64> = y.iter().map(|&v| self.normalization.forward(v)).collect();
        let mut summary = p.summary().clone();
        summary.append(&self.kernel, p.basis(), x, &y, threads)?;
        let posterior = SparsePosterior::new(
            &self.kernel,
            self.noise_variance,
            p.basis().clone(),
            p.requested_jitter(),
            summary,
        )?;
        Ok(Self {
            kernel: self.kernel.clone(),
            noise_variance: self.noise_variance,
            normalization: self.normalization,
            dim: self.dim,
            posterior: Posterior::Sparse(posterior),
            noise_growth: self.noise_growth.clone(),
            query_factor: OnceLock::new(),
            support: InputBox::grown(self.support.as_ref(), x),
        })
    }

    /// Log marginal likelihood of the normalised outputs (the VFE bound for
    /// a sparse GP): `-1/2 y~^T alpha - 1/2 log|K + s2 I| - n/2 log 2 pi`.
    pub fn log_marginal_likelihood(&self) -> f64 {
        match &self.posterior {
            Posterior::Exact { data, chol, alpha } => {
                let y: Vec<f64> = data
                    .y()
                    .iter()
                    .map(|&v| self.normalization.forward(v))
                    .collect();
                -0.5 * dot(&y, alpha) - 0.5 * chol.log_det() - 0.5 * y.len() as f64 * LN_2PI
            }
            Posterior::Sparse(p) => p.bound(),
        }
    }

    /// Latent mean and variance in normalised units (eqs. 5-6; §9 for a
    /// sparse GP), batched: `m = features^T weights`, `v = k** - |V_*|^2`.
    pub fn predict_normalised(&self, x: MatRef<'_, f64>) -> Result<(Vec<f64>, Vec<f64>)> {
        validate_queries(x, self.dim)?;
        let features = self.basis_features(x);
        let mean = mat_t_vec(features.as_ref(), self.mean_weights());
        let v = self.project(features.as_ref());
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

    /// The latent mean and covariance at all rows of `x` jointly
    /// (method.md §11.1), physical units: `k(a, b) - V_a^T V_b`.
    pub fn predict_joint(&self, x: MatRef<'_, f64>) -> Result<JointGaussian> {
        validate_queries(x, self.dim)?;
        let features = self.basis_features(x);
        let mean = mat_t_vec(features.as_ref(), self.mean_weights());
        let v = self.project(features.as_ref());
        let explained = at_b(v.as_ref(), v.as_ref());
        let mut cov = self.kernel.cross(x, x);
        let n = self.normalization;
        for j in 0..cov.ncols() {
            for i in 0..cov.nrows() {
                cov[(i, j)] = n.back_variance(cov[(i, j)] - explained[(i, j)]);
            }
        }
        Ok(JointGaussian::new(
            mean.iter().map(|&m| n.back(m)).collect(),
            cov,
            vec![n.back_variance(self.noise_variance); x.nrows()],
        ))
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

/// `D^-1/2 U^T` over the kept eigendirections of `K(x, x)`, with
/// `D = l + shift` (method.md §8.1): the rows of `A^-1/2`'s spectral form
/// that `Q` needs to within [`QUERY_TOLERANCE`].
fn truncated_inverse_root(kernel: &Kernel, x: MatRef<'_, f64>, shift: f64) -> Result<Mat<f64>> {
    let k = kernel.gram(x);
    let eig = k
        .self_adjoint_eigen(Side::Lower)
        .map_err(|_| EngineError::Eigen)?;
    let n = k.nrows();
    let values: Vec<f64> = (0..n).map(|i| eig.S()[i].max(0.0)).collect();
    // Eigenvalues within n eps l_max of zero are the solver's rounding:
    // dropping them perturbs K_SS by no more than the Cholesky factor of
    // the exact path already does (backward error), so they count as 0.
    let top = values.iter().copied().fold(0.0, f64::max);
    let floor = n as f64 * f64::EPSILON * top;
    // Above it, (u_i^T k(z))^2 <= l_i k(z, z) (the joint Gram of X and z
    // is PSD), so dropping direction i moves Q(z, z') by at most
    // l_i / (l_i + shift) times sqrt(k(z, z) k(z', z')).
    let shares: Vec<f64> = values
        .iter()
        .map(|&l| if l <= floor { 0.0 } else { l / (l + shift) })
        .collect();
    let kept = kept_directions(&shares);
    let u = eig.U();
    Ok(Mat::from_fn(kept.len(), n, |r, j| {
        let i = kept[r];
        u[(j, i)] / (values[i] + shift).sqrt()
    }))
}

/// The directions to keep, given each one's share of `Q`: all but the
/// smallest shares whose sum stays within [`QUERY_TOLERANCE`], in their
/// original order.
fn kept_directions(shares: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..shares.len()).collect();
    order.sort_by(|&a, &b| shares[a].total_cmp(&shares[b]));
    let mut dropped = 0.0;
    let mut cut = 0;
    for &i in &order {
        if dropped + shares[i] > QUERY_TOLERANCE {
            break;
        }
        dropped += shares[i];
        cut += 1;
    }
    let mut kept = order.split_off(cut);
    kept.sort_unstable();
    kept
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
    // Every matrix here is symmetric: only lower triangles are made.
    let k = kernel.gram_lower(x);
    let chol = Cholesky::factor_shifted(k.as_ref(), noise)?;
    let alpha = chol.solve_vec(y);
    let n = y.len();
    let lml = -0.5 * dot(y, &alpha) - 0.5 * chol.log_det() - 0.5 * n as f64 * LN_2PI;
    // Q = alpha alpha^T - K^-1, made where K^-1's entries were.
    let mut q = chol.inverse_lower();
    for j in 0..n {
        for i in j..n {
            q[(i, j)] = alpha[i] * alpha[j] - q[(i, j)];
        }
    }
    let mut grad: Vec<f64> = kernel
        .contract_gradient_gram(x, k.as_ref(), q.as_ref())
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

/// Rows of training inputs a residual pass takes at a time, so a sparse
/// source's many samples need memory for one block only.
const RESIDUAL_BLOCK: usize = 4096;

impl GpModel {
    /// The growth of this model's noise (method.md §10.2), from its
    /// residuals at its training samples `x`, `y` (physical outputs):
    /// `y~_i - mu(x_i)`, normalised, block by block.
    pub fn residual_noise_growth(&self, x: MatRef<'_, f64>, y: &[f64]) -> NoiseGrowth {
        let norm = self.normalization();
        let mut residuals = Vec::with_capacity(y.len());
        let n = x.nrows();
        for start in (0..n).step_by(RESIDUAL_BLOCK) {
            let len = RESIDUAL_BLOCK.min(n - start);
            let features = self.basis_features(x.subrows(start, len));
            let mean = mat_t_vec(features.as_ref(), self.mean_weights());
            residuals.extend(
                y[start..start + len]
                    .iter()
                    .zip(mean)
                    .map(|(v, m)| norm.forward(*v) - m),
            );
        }
        NoiseGrowth::of_residuals(x, &residuals)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::squared_exponential::SquaredExponential;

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
            (KernelKind::LinearSe, vec![-1.0, -4.0, -0.7, -2.5, -1.5]),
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

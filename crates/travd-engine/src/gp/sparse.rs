//! Sparse sources (method.md §9): a source GP summarised by m basis
//! functions, so conditioning on n samples costs O(n m^2) once and O(m^2)
//! per query, with no n x n matrix anywhere.
//!
//! Two bases share one algebra. For the squared-exponential kernel the basis
//! is a set of inducing inputs U (Titsias 2009, the VFE posterior): features
//! `psi(z) = K(U, z)`, prior `K_UU`. For the linear kernel the weight-space
//! view is exact and needs no inducing inputs: `psi(z) = [sqrt(a3),
//! sqrt(a4) z]`, prior I, and `psi(x)^T psi(x') = k(x, x')`. For their sum
//! (`linear_se`, §2.1) the basis is the line's weights beside inducing
//! inputs for the departure: the line stays exact and only the departure
//! is approximated.
//!
//! With `Phi = sum_i psi(x_i) psi(x_i)^T`, `b = sum_i psi(x_i) y_i`,
//! `K_UU = L L^T` and `L^-1 Phi L^-T / s2 = P diag(e) P^T` (§9.2):
//! - mean `mu_S(z) = psi(z)^T w`, `w = L^-T P diag(1/(1+e)) P^T L^-1 b / s2`;
//! - `Q(z, z') = psi(z)^T (K_UU^-1 - Sigma) psi(z') = (T psi(z))^T (T psi(z'))`
//!   with `T = diag(sqrt(e/(1+e))) P^T L^-1`.
//!
//! The data enter only through (Phi, b, y^T y, n, tr K_ff): appending samples
//! adds to them (a rank-k update) without touching the old samples.

use faer::{Mat, MatRef, Side};

use crate::base::error::{EngineError, Result, ensure_finite};
use crate::base::linalg::{Cholesky, a_b, column, dot, mat_t_vec};
use crate::base::normal::LN_2PI;
use crate::base::parallel::parallel_map;
use crate::kernels::covariance::CovarianceFunction;
use crate::kernels::kernel::{Kernel, KernelKind};
use crate::kernels::linear::Linear;
use crate::kernels::point_basis::PointBasis;

/// Jitter added to `K_UU`'s diagonal, relative to its mean diagonal (the
/// signal variance): inducing inputs closer than the length scale make
/// `K_UU` numerically singular, and a fixed jitter keeps the bound and its
/// gradient smooth (GPflow's default is the same 1e-6).
pub const INDUCING_JITTER: f64 = 1e-6;

/// Samples per block when accumulating over the data: bounds the working
/// memory at m x BLOCK and gives the threads independent work.
const BLOCK: usize = 4096;

/// The basis functions of a sparse source.
#[derive(Debug, Clone, PartialEq)]
pub enum Basis {
    /// Inducing inputs, one row each: `psi(z) = K(U, z)`, prior `K_UU`.
    Inducing(Mat<f64>),
    /// The linear kernel's weight space (exact): `psi(z) = [sqrt(a3),
    /// sqrt(a4) z]`, prior I.
    LinearWeights,
    /// `linear_se`'s basis (§9.1): the line's weights, then the departure's
    /// inducing inputs, `psi(z) = [sqrt(a3), sqrt(a4) z, K_se(U, z)]`, prior
    /// `diag(I, K_se(U, U))`. Inducing inputs alone under the whole sum ran
    /// away (their prior is the line's rank two plus a departure that may
    /// be small).
    LineAndInducing(Mat<f64>),
}

impl Basis {
    /// The basis a kernel family uses by default, given inducing inputs for
    /// kernels that need them.
    pub fn for_kernel(kind: KernelKind, inducing: impl FnOnce() -> Mat<f64>) -> Self {
        match kind {
            KernelKind::SquaredExponential => Self::Inducing(inducing()),
            KernelKind::Linear => Self::LinearWeights,
            KernelKind::LinearSe => Self::LineAndInducing(inducing()),
        }
    }

    /// Number of basis functions m for inputs of dimension `d`.
    pub fn size(&self, d: usize) -> usize {
        match self {
            Self::Inducing(u) => u.nrows(),
            Self::LinearWeights => d + 1,
            Self::LineAndInducing(u) => d + 1 + u.nrows(),
        }
    }

    /// The inducing inputs, if the basis has them.
    pub fn inducing(&self) -> Option<MatRef<'_, f64>> {
        match self {
            Self::Inducing(u) | Self::LineAndInducing(u) => Some(u.as_ref()),
            Self::LinearWeights => None,
        }
    }

    /// Checks the basis can be used with `kernel` on `d` features.
    pub fn validate(&self, kernel: &Kernel, d: usize) -> Result<()> {
        match (self, kernel) {
            (Self::Inducing(_), Kernel::LinearSe(_)) => Err(EngineError::InvalidParameter {
                name: "sparse basis",
                reason: "linear_se needs the line's weights beside its inducing inputs".into(),
            }),
            (Self::Inducing(u), _) | (Self::LineAndInducing(u), Kernel::LinearSe(_)) => {
                if u.nrows() == 0 {
                    return Err(EngineError::Empty {
                        what: "inducing inputs",
                    });
                }
                if u.ncols() != d {
                    return Err(EngineError::DimensionMismatch {
                        what: "inducing input",
                        expected: d,
                        got: u.ncols(),
                    });
                }
                let flat: Vec<f64> = (0..u.nrows())
                    .flat_map(|i| (0..d).map(move |j| (i, j)))
                    .map(|(i, j)| u[(i, j)])
                    .collect();
                ensure_finite("inducing inputs", &flat)
            }
            (Self::LinearWeights, Kernel::Linear(_)) => Ok(()),
            (Self::LinearWeights, _) => Err(EngineError::InvalidParameter {
                name: "sparse basis",
                reason: "the weight-space basis is exact only for the linear kernel".into(),
            }),
            (Self::LineAndInducing(_), _) => Err(EngineError::InvalidParameter {
                name: "sparse basis",
                reason: "the line-and-inducing basis is linear_se's".into(),
            }),
        }
    }

    /// `psi(z)` for each row of `z`: an m x n_z matrix.
    pub fn features(&self, kernel: &Kernel, z: MatRef<'_, f64>) -> Mat<f64> {
        match (self, kernel) {
            (Self::Inducing(u), _) => kernel.cross(u.as_ref(), z),
            (Self::LinearWeights, Kernel::Linear(k)) => line_features(k, z),
            (Self::LineAndInducing(u), Kernel::LinearSe(k)) => {
                let line = line_features(&k.linear(), z);
                let se = k.se().cross(u.as_ref(), z);
                let d1 = line.nrows();
                Mat::from_fn(d1 + se.nrows(), z.nrows(), |r, i| {
                    if r < d1 {
                        line[(r, i)]
                    } else {
                        se[(r - d1, i)]
                    }
                })
            }
            // `validate` refuses these pairings before any use.
            (Self::LinearWeights | Self::LineAndInducing(_), _) => Mat::zeros(0, z.nrows()),
        }
    }

    /// [`Self::features`] one point at a time (the query path's form).
    pub fn point_basis(&self, kernel: &Kernel, dim: usize) -> PointBasis {
        match (self, kernel) {
            (Self::Inducing(u), _) => PointBasis::kernel_against(kernel, u.as_ref()),
            (Self::LinearWeights, Kernel::Linear(k)) => PointBasis::linear_weights(k, dim),
            (Self::LineAndInducing(u), Kernel::LinearSe(k)) => {
                PointBasis::line_and_inducing(&k.linear(), &k.se(), u.as_ref())
            }
            // `validate` refuses these pairings before any use.
            (Self::LinearWeights | Self::LineAndInducing(_), _) => {
                PointBasis::kernel_against(kernel, Mat::zeros(0, dim).as_ref())
            }
        }
    }

    /// The prior covariance of the m basis weights: `K_UU + jitter I`, I,
    /// or `diag(I, K_se(U, U) + jitter I)`.
    pub fn prior(&self, kernel: &Kernel, jitter: f64, m: usize) -> Mat<f64> {
        match (self, kernel) {
            (Self::Inducing(u), _) => with_jitter(kernel.gram(u.as_ref()), jitter),
            (Self::LineAndInducing(u), Kernel::LinearSe(k)) => {
                let se = with_jitter(k.se().gram(u.as_ref()), jitter);
                let d1 = m - se.nrows();
                Mat::from_fn(m, m, |i, j| match (i.checked_sub(d1), j.checked_sub(d1)) {
                    (Some(a), Some(b)) => se[(a, b)],
                    _ => f64::from(u8::from(i == j)),
                })
            }
            _ => Mat::from_fn(m, m, |i, j| f64::from(u8::from(i == j))),
        }
    }
}

/// `k + jitter I`.
pub(crate) fn with_jitter(mut k: Mat<f64>, jitter: f64) -> Mat<f64> {
    for i in 0..k.nrows() {
        k[(i, i)] += jitter;
    }
    k
}

/// The linear kernel's weight-space features `[sqrt(a3), sqrt(a4) z]` of
/// each row of `z` ((d + 1) x n_z).
fn line_features(k: &Linear, z: MatRef<'_, f64>) -> Mat<f64> {
    let (s3, s4) = (k.a3.sqrt(), k.a4.sqrt());
    Mat::from_fn(z.ncols() + 1, z.nrows(), |r, i| {
        if r == 0 { s3 } else { s4 * z[(i, r - 1)] }
    })
}

/// What a sparse source keeps of its data, in normalised output units and
/// at fixed hyperparameters (§9.1).
#[derive(Debug, Clone, PartialEq)]
pub struct SparseSummary {
    /// Samples summarised.
    pub n: usize,
    /// `Phi = sum_i psi(x_i) psi(x_i)^T` (m x m).
    pub phi: Mat<f64>,
    /// `b = sum_i psi(x_i) y_i`.
    pub b: Vec<f64>,
    /// `sum_i y_i^2`.
    pub yty: f64,
    /// `sum_i k(x_i, x_i)`.
    pub trace_kff: f64,
}

impl SparseSummary {
    /// An empty summary over m basis functions.
    pub fn empty(m: usize) -> Self {
        Self {
            n: 0,
            phi: Mat::zeros(m, m),
            b: vec![0.0; m],
            yty: 0.0,
            trace_kff: 0.0,
        }
    }

    /// Summarises `x` (one row per sample) and normalised outputs `y`,
    /// block by block on up to `threads` threads.
    pub fn of(
        kernel: &Kernel,
        basis: &Basis,
        x: MatRef<'_, f64>,
        y: &[f64],
        threads: usize,
    ) -> Result<Self> {
        let mut s = Self::empty(basis.size(x.ncols()));
        s.append(kernel, basis, x, y, threads)?;
        Ok(s)
    }

    /// Adds samples: `Phi += Psi Psi^T`, `b += Psi y` (a rank-k update).
    pub fn append(
        &mut self,
        kernel: &Kernel,
        basis: &Basis,
        x: MatRef<'_, f64>,
        y: &[f64],
        threads: usize,
    ) -> Result<()> {
        if x.nrows() != y.len() {
            return Err(EngineError::DimensionMismatch {
                what: "number of outputs",
                expected: x.nrows(),
                got: y.len(),
            });
        }
        ensure_finite("outputs", y)?;
        let m = self.b.len();
        if basis.size(x.ncols()) != m {
            return Err(EngineError::DimensionMismatch {
                what: "sparse basis size",
                expected: m,
                got: basis.size(x.ncols()),
            });
        }
        let parts = parallel_map(blocks(x.nrows()), threads, |(start, len)| {
            let xb = x.subrows(start, len);
            let f = basis.features(kernel, xb);
            let yb = &y[start..start + len];
            let phi = a_b(f.as_ref(), f.transpose());
            let b = mat_t_vec(f.transpose(), yb);
            let trace: f64 = kernel.diag(xb).iter().sum();
            (phi, b, dot(yb, yb), trace)
        });
        for (phi, b, yty, trace) in parts {
            self.phi += phi;
            for (acc, v) in self.b.iter_mut().zip(b) {
                *acc += v;
            }
            self.yty += yty;
            self.trace_kff += trace;
        }
        self.n += x.nrows();
        Ok(())
    }
}

/// `(start, len)` of each block of `n` samples.
pub(crate) fn blocks(n: usize) -> Vec<(usize, usize)> {
    (0..n.div_ceil(BLOCK))
        .map(|k| (k * BLOCK, BLOCK.min(n - k * BLOCK)))
        .collect()
}

/// The sparse posterior of a source: a summary conditioned on at fixed
/// hyperparameters, with everything queries need precomputed.
#[derive(Debug, Clone)]
pub struct SparsePosterior {
    basis: Basis,
    jitter: f64,
    summary: SparseSummary,
    chol_prior: Cholesky,
    eigen: Vec<f64>,
    weights: Vec<f64>,
    projection: Mat<f64>,
    bound: f64,
}

impl SparsePosterior {
    /// Conditions `basis` under `kernel` and noise variance `noise`
    /// (normalised units) on `summary`; `jitter` is added to the prior's
    /// diagonal (absolute).
    pub fn new(
        kernel: &Kernel,
        noise: f64,
        basis: Basis,
        jitter: f64,
        summary: SparseSummary,
    ) -> Result<Self> {
        let m = summary.b.len();
        if summary.n == 0 {
            return Err(EngineError::Empty {
                what: "sparse source data",
            });
        }
        let chol_prior = Cholesky::factor(basis.prior(kernel, jitter, m).as_ref())?;
        if chol_prior.dim() != m {
            return Err(EngineError::DimensionMismatch {
                what: "sparse basis size",
                expected: m,
                got: chol_prior.dim(),
            });
        }
        // E = L^-1 Phi L^-T / s2, symmetrised against rounding (§9.2).
        let x = chol_prior.lower_solve(summary.phi.as_ref());
        let e = chol_prior.lower_solve(x.transpose());
        let e = Mat::from_fn(m, m, |i, j| 0.5 * (e[(i, j)] + e[(j, i)]) / noise);
        let eig = e
            .self_adjoint_eigen(Side::Lower)
            .map_err(|_| EngineError::Eigen)?;
        let p = eig.U().to_owned();
        let eigen: Vec<f64> = (0..m).map(|i| eig.S()[i].max(0.0)).collect();
        // r = L^-1 b / s2; w = L^-T P diag(1/(1+e)) P^T r.
        let mut r = chol_prior.lower_solve(column(&summary.b).as_ref());
        for v in r.col_mut(0).iter_mut() {
            *v /= noise;
        }
        let pr = a_b(p.transpose(), r.as_ref());
        let scaled = Mat::from_fn(m, 1, |i, _| pr[(i, 0)] / (1.0 + eigen[i]));
        let mut w = a_b(p.as_ref(), scaled.as_ref());
        chol_prior.solve_upper_in_place(w.as_mut());
        // T^T = L^-T P diag(sqrt(e/(1+e))).
        let mut t_t = Mat::from_fn(m, m, |i, j| {
            p[(i, j)] * (eigen[j] / (1.0 + eigen[j])).sqrt()
        });
        chol_prior.solve_upper_in_place(t_t.as_mut());
        let n = summary.n as f64;
        let data_fit: f64 = (0..m).map(|i| pr[(i, 0)] * scaled[(i, 0)]).sum();
        // The VFE bound (§9.3), from the summary alone.
        let bound = -0.5 * n * LN_2PI
            - 0.5 * eigen.iter().map(|v| v.ln_1p()).sum::<f64>()
            - 0.5 * n * noise.ln()
            - 0.5 * summary.yty / noise
            + 0.5 * data_fit
            - 0.5 * summary.trace_kff / noise
            + 0.5 * eigen.iter().sum::<f64>();
        Ok(Self {
            basis,
            jitter,
            summary,
            chol_prior,
            eigen,
            weights: w.col(0).iter().copied().collect(),
            projection: t_t.transpose().to_owned(),
            bound,
        })
    }

    /// The basis.
    pub fn basis(&self) -> &Basis {
        &self.basis
    }

    /// Jitter on the prior's diagonal (absolute), including any the
    /// factorisation had to add.
    pub fn jitter(&self) -> f64 {
        self.jitter + self.chol_prior.jitter()
    }

    /// Jitter asked for (absolute), without the factorisation's fallback.
    pub fn requested_jitter(&self) -> f64 {
        self.jitter
    }

    /// The data summary.
    pub fn summary(&self) -> &SparseSummary {
        &self.summary
    }

    /// `w`: the posterior mean is `psi(z)^T w`.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// `T`: `Q(z, z') = (T psi(z))^T (T psi(z'))`.
    pub fn projection(&self) -> MatRef<'_, f64> {
        self.projection.as_ref()
    }

    /// Eigenvalues e of `L^-1 Phi L^-T / s2`.
    pub fn eigenvalues(&self) -> &[f64] {
        &self.eigen
    }

    /// The prior's Cholesky factor L.
    pub fn prior_factor(&self) -> &Cholesky {
        &self.chol_prior
    }

    /// The VFE bound on the log marginal likelihood (normalised outputs).
    pub fn bound(&self) -> f64 {
        self.bound
    }
}

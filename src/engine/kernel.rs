//! Covariance functions (method.md §2): squared-exponential ARD (eq. 3),
//! linear (eq. 4) and their sum (§2.1, [`LinearSe`]), behind one interface, with hyperparameters exchanged in
//! log space so optimisation is unconstrained in sign.

use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

use super::error::{EngineError, Result};
pub use super::linear_se::LinearSe;
use super::normal::exp_nonpositive;
use super::simd::{MulAdd, Unfused};

/// Which family a kernel belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KernelKind {
    /// eq. 3, used for slip.
    SquaredExponential,
    /// eq. 4, the paper's kernel for power.
    Linear,
    /// eq. 4 plus eq. 3 (§2.1): a line and a smooth departure from it.
    LinearSe,
}

impl KernelKind {
    /// Parses `se`, `squared_exponential`, `linear`, `linear_se`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "se" | "squared_exponential" | "rbf" => Some(Self::SquaredExponential),
            "linear" => Some(Self::Linear),
            "linear_se" | "linear+se" => Some(Self::LinearSe),
            _ => None,
        }
    }

    /// The name the export and the APIs use.
    pub fn name(self) -> &'static str {
        match self {
            Self::SquaredExponential => "squared_exponential",
            Self::Linear => "linear",
            Self::LinearSe => "linear_se",
        }
    }

    /// Number of kernel hyperparameters for d features.
    pub fn n_params(self, d: usize) -> usize {
        match self {
            Self::SquaredExponential => 1 + d,
            Self::Linear => 2,
            Self::LinearSe => 3 + d,
        }
    }
}

/// The operations a GP needs from a covariance function.
pub trait CovarianceFunction {
    /// Hyperparameters in log space, in a fixed order.
    fn log_params(&self) -> Vec<f64>;
    /// K(A, B): one row per point of A, one column per point of B.
    fn cross(&self, a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64>;
    /// k(x, x) for each point.
    fn diag(&self, a: MatRef<'_, f64>) -> Vec<f64>;
    /// K(X, X), computing each symmetric pair once.
    fn gram(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        let n = x.nrows();
        let mut k = Mat::<f64>::zeros(n, n);
        for j in 0..n {
            let column = self.cross(x.subrows(j, n - j), x.subrows(j, 1));
            for i in j..n {
                k[(i, j)] = column[(i - j, 0)];
                k[(j, i)] = column[(i - j, 0)];
            }
        }
        k
    }
    /// K(X, X) with only its lower triangle (the diagonal included)
    /// filled: all a Cholesky factor and [`Self::contract_gradient_gram`]
    /// read.
    fn gram_lower(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        self.gram(x)
    }
    /// [`Self::contract_gradient`] for A = B = X, with `k` = K(X, X) and a
    /// symmetric `q` of which only the lower triangles are read: each
    /// off-diagonal pair is visited once and counted twice.
    fn contract_gradient_gram(
        &self,
        x: MatRef<'_, f64>,
        k: MatRef<'_, f64>,
        q: MatRef<'_, f64>,
    ) -> Vec<f64> {
        let full = |m: MatRef<'_, f64>| {
            Mat::from_fn(m.nrows(), m.ncols(), |i, j| {
                if i >= j { m[(i, j)] } else { m[(j, i)] }
            })
        };
        self.contract_gradient(x, x, full(k).as_ref(), full(q).as_ref())
    }
    /// For each log hyperparameter theta_j, sum_ab q_ab dK(A,B)_ab/dtheta_j:
    /// the contraction the log marginal likelihood gradient (and the sparse
    /// bound's, with A the inducing inputs) needs, without building one
    /// derivative matrix per parameter. `k` is K(A, B), already computed by
    /// the caller.
    fn contract_gradient(
        &self,
        a: MatRef<'_, f64>,
        b: MatRef<'_, f64>,
        k: MatRef<'_, f64>,
        q: MatRef<'_, f64>,
    ) -> Vec<f64>;
}

/// eq. 3: `k(x,x') = a1 exp(-(x-x')^T diag(a2) (x-x'))`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SquaredExponential {
    /// Signal variance a1.
    pub a1: f64,
    /// Inverse squared length scales a2, one per feature.
    pub a2: Vec<f64>,
}

/// eq. 4: `k(x,x') = a3 + a4 x^T x'`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Linear {
    /// Offset variance a3.
    pub a3: f64,
    /// Slope variance a4.
    pub a4: f64,
}

/// A kernel of one family; serialises as its bare hyperparameters
/// (`{a1, a2}`, `{a3, a4}` or `{a3, a4, a1, a2}`), the model export's
/// format. Each family refuses the others' fields, so exactly one reads a
/// given form (and the OpenAPI `oneOf` holds: the sum's fields would
/// otherwise satisfy the parts' schemas too).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(untagged)]
pub enum Kernel {
    /// eq. 4 + eq. 3.
    LinearSe(LinearSe),
    /// eq. 3.
    SquaredExponential(SquaredExponential),
    /// eq. 4.
    Linear(Linear),
}

impl Kernel {
    /// The family.
    pub fn kind(&self) -> KernelKind {
        match self {
            Self::SquaredExponential(_) => KernelKind::SquaredExponential,
            Self::Linear(_) => KernelKind::Linear,
            Self::LinearSe(_) => KernelKind::LinearSe,
        }
    }

    /// Builds a kernel of `kind` for `d` features from log hyperparameters.
    pub fn from_log_params(kind: KernelKind, d: usize, p: &[f64]) -> Self {
        match kind {
            KernelKind::SquaredExponential => Self::SquaredExponential(SquaredExponential {
                a1: p[0].exp(),
                a2: p[1..=d].iter().map(|v| v.exp()).collect(),
            }),
            KernelKind::Linear => Self::Linear(Linear {
                a3: p[0].exp(),
                a4: p[1].exp(),
            }),
            KernelKind::LinearSe => Self::LinearSe(LinearSe::from_log_params(&p[..3 + d])),
        }
    }

    /// Checks the hyperparameters are positive and finite and fit `d` features.
    pub fn validate(&self, d: usize) -> Result<()> {
        let a2 = match self {
            Self::SquaredExponential(k) => Some(&k.a2),
            Self::LinearSe(k) => Some(&k.a2),
            Self::Linear(_) => None,
        };
        if let Some(a2) = a2
            && a2.len() != d
        {
            return Err(EngineError::DimensionMismatch {
                what: "kernel a2 (one per feature)",
                expected: d,
                got: a2.len(),
            });
        }
        let values = match self {
            Self::SquaredExponential(k) => {
                let mut v = vec![k.a1];
                v.extend(&k.a2);
                v
            }
            Self::Linear(k) => vec![k.a3, k.a4],
            Self::LinearSe(k) => {
                let mut v = vec![k.a3, k.a4, k.a1];
                v.extend(&k.a2);
                v
            }
        };
        if values.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(EngineError::InvalidParameter {
                name: "kernel hyperparameters",
                reason: format!("all must be positive and finite, got {values:?}"),
            });
        }
        Ok(())
    }

    fn inner(&self) -> &dyn CovarianceFunction {
        match self {
            Self::SquaredExponential(k) => k,
            Self::Linear(k) => k,
            Self::LinearSe(k) => k,
        }
    }
}

impl CovarianceFunction for Kernel {
    fn log_params(&self) -> Vec<f64> {
        self.inner().log_params()
    }
    fn cross(&self, a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
        self.inner().cross(a, b)
    }
    fn diag(&self, a: MatRef<'_, f64>) -> Vec<f64> {
        self.inner().diag(a)
    }
    fn gram(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        self.inner().gram(x)
    }
    fn gram_lower(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        self.inner().gram_lower(x)
    }
    fn contract_gradient_gram(
        &self,
        x: MatRef<'_, f64>,
        k: MatRef<'_, f64>,
        q: MatRef<'_, f64>,
    ) -> Vec<f64> {
        self.inner().contract_gradient_gram(x, k, q)
    }
    fn contract_gradient(
        &self,
        a: MatRef<'_, f64>,
        b: MatRef<'_, f64>,
        k: MatRef<'_, f64>,
        q: MatRef<'_, f64>,
    ) -> Vec<f64> {
        self.inner().contract_gradient(a, b, k, q)
    }
}

impl SquaredExponential {
    /// One column's share of a gradient contraction, counted `times`:
    /// `w_i = q_ij k_ij` for the rows i of `a_cols` from `from` on,
    /// against the other point, whose feature m is `b(m)`.
    fn add_column(
        &self,
        g: &mut [f64],
        w: &[f64],
        a_cols: &[Vec<f64>],
        from: usize,
        b: impl Fn(usize) -> f64,
        times: f64,
    ) {
        // d k / d log a1 = k
        g[0] += times * w.iter().sum::<f64>();
        // d k / d log a2_m = -a2_m (x_m - x'_m)^2 k
        for (m, am) in a_cols.iter().enumerate() {
            let bm = b(m);
            let s: f64 = w
                .iter()
                .zip(&am[from..])
                .map(|(w, x)| {
                    let dm = x - bm;
                    w * dm * dm
                })
                .sum();
            g[1 + m] -= times * self.a2[m] * s;
        }
    }

    /// Each feature column of `a` times sqrt(a2), contiguous.
    pub(super) fn scaled_columns(&self, a: MatRef<'_, f64>) -> Vec<Vec<f64>> {
        self.a2
            .iter()
            .enumerate()
            .map(|(k, w)| {
                let scale = w.sqrt();
                (0..a.nrows()).map(|i| a[(i, k)] * scale).collect()
            })
            .collect()
    }

    /// `col_i = a1 exp(-sum_k (a_k[i] - b_k)^2)` for a zeroed `col`, from
    /// each feature's scaled column `a_k` and the other point's scaled
    /// coordinate `b_k`: contiguous slices, so the exponential vectorises.
    #[inline(always)]
    pub(super) fn fill_column<'a, M: MulAdd>(
        &self,
        col: &mut [f64],
        features: impl Iterator<Item = (&'a [f64], f64)>,
    ) {
        for (ak, bk) in features {
            for (c, &ai) in col.iter_mut().zip(ak) {
                let d = ai - bk;
                *c = M::mul_add(-d, d, *c);
            }
        }
        exp_nonpositive::<M>(col);
        for c in col.iter_mut() {
            *c *= self.a1;
        }
    }
}

impl CovarianceFunction for SquaredExponential {
    fn log_params(&self) -> Vec<f64> {
        let mut p = vec![self.a1.ln()];
        p.extend(self.a2.iter().map(|v| v.ln()));
        p
    }

    fn cross(&self, a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
        // Column by column over contiguous slices so the exponential
        // vectorises; features pre-scaled by sqrt(a2).
        let (n, m) = (a.nrows(), b.nrows());
        let scale: Vec<f64> = self.a2.iter().map(|w| w.sqrt()).collect();
        let a_scaled = self.scaled_columns(a);
        let mut out = Mat::<f64>::zeros(n, m);
        for j in 0..m {
            let features = a_scaled
                .iter()
                .zip(&scale)
                .enumerate()
                .map(|(k, (ak, s))| (ak.as_slice(), b[(j, k)] * s));
            self.fill_column::<Unfused>(out.col_as_slice_mut(j), features);
        }
        out
    }

    fn diag(&self, a: MatRef<'_, f64>) -> Vec<f64> {
        vec![self.a1; a.nrows()]
    }

    fn gram(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        // The lower triangle, mirrored: half the exponentials of
        // `cross(x, x)`.
        let mut out = self.gram_lower(x);
        for j in 0..out.ncols() {
            for i in j + 1..out.nrows() {
                out[(j, i)] = out[(i, j)];
            }
        }
        out
    }

    fn gram_lower(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        // Column by column over contiguous slices (the vectorised
        // exponential, as in `cross`, entry for entry the same arithmetic).
        let n = x.nrows();
        let scaled = self.scaled_columns(x);
        let mut out = Mat::<f64>::zeros(n, n);
        for j in 0..n {
            let features = scaled.iter().map(|xk| (&xk[j..], xk[j]));
            self.fill_column::<Unfused>(&mut out.col_as_slice_mut(j)[j..], features);
        }
        out
    }

    fn contract_gradient_gram(
        &self,
        x: MatRef<'_, f64>,
        k: MatRef<'_, f64>,
        q: MatRef<'_, f64>,
    ) -> Vec<f64> {
        let n = x.nrows();
        let mut g = vec![0.0; 1 + self.a2.len()];
        let x_cols = feature_columns(x);
        let mut qk = vec![0.0; n];
        for j in 0..n {
            let below = &mut qk[..n - j - 1];
            for (r, v) in below.iter_mut().enumerate() {
                let i = j + 1 + r;
                *v = q[(i, j)] * k[(i, j)];
            }
            // The pairs below the diagonal twice, the diagonal (where only
            // d k / d log a1 = k is not zero) once.
            self.add_column(&mut g, below, &x_cols, j + 1, |m| x_cols[m][j], 2.0);
            g[0] += q[(j, j)] * k[(j, j)];
        }
        g
    }

    fn contract_gradient(
        &self,
        a: MatRef<'_, f64>,
        b: MatRef<'_, f64>,
        k: MatRef<'_, f64>,
        q: MatRef<'_, f64>,
    ) -> Vec<f64> {
        let n = a.nrows();
        let mut g = vec![0.0; 1 + self.a2.len()];
        let a_cols = feature_columns(a);
        let mut qk = vec![0.0; n];
        for j in 0..b.nrows() {
            for (i, v) in qk.iter_mut().enumerate() {
                *v = q[(i, j)] * k[(i, j)];
            }
            self.add_column(&mut g, &qk, &a_cols, 0, |m| b[(j, m)], 1.0);
        }
        g
    }
}

/// The feature columns of `a`, contiguous, so the inner loops over them
/// vectorise.
fn feature_columns(a: MatRef<'_, f64>) -> Vec<Vec<f64>> {
    (0..a.ncols())
        .map(|m| (0..a.nrows()).map(|i| a[(i, m)]).collect())
        .collect()
}

impl CovarianceFunction for Linear {
    fn log_params(&self) -> Vec<f64> {
        vec![self.a3.ln(), self.a4.ln()]
    }

    fn cross(&self, a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
        let d = a.ncols();
        Mat::from_fn(a.nrows(), b.nrows(), |i, j| {
            self.a3 + self.a4 * (0..d).map(|k| a[(i, k)] * b[(j, k)]).sum::<f64>()
        })
    }

    fn diag(&self, a: MatRef<'_, f64>) -> Vec<f64> {
        (0..a.nrows())
            .map(|i| self.a3 + self.a4 * (0..a.ncols()).map(|k| a[(i, k)].powi(2)).sum::<f64>())
            .collect()
    }

    fn contract_gradient(
        &self,
        a: MatRef<'_, f64>,
        b: MatRef<'_, f64>,
        k: MatRef<'_, f64>,
        q: MatRef<'_, f64>,
    ) -> Vec<f64> {
        let mut g = [0.0; 2];
        for j in 0..b.nrows() {
            for i in 0..a.nrows() {
                // d k / d log a3 = a3; d k / d log a4 = a4 x.x' = k - a3
                g[0] += q[(i, j)] * self.a3;
                g[1] += q[(i, j)] * (k[(i, j)] - self.a3);
            }
        }
        g.to_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn se_gram_is_cross_of_x_with_itself_to_the_bit_and_symmetric() {
        let k = SquaredExponential {
            a1: 1.7,
            a2: vec![0.3, 2.5],
        };
        // 37 rows: column slices of every length mod the vector width.
        let x = Mat::from_fn(37, 2, |i, j| ((i * 7 + j * 3) % 11) as f64 * 0.37 - 1.1);
        let (gram, cross) = (k.gram(x.as_ref()), k.cross(x.as_ref(), x.as_ref()));
        for i in 0..37 {
            for j in 0..37 {
                assert_eq!(
                    gram[(i, j)].to_bits(),
                    cross[(i, j)].to_bits(),
                    "({i}, {j})"
                );
                assert_eq!(gram[(i, j)], gram[(j, i)]);
            }
            assert_eq!(gram[(i, i)], 1.7);
        }
    }

    /// The contraction over one triangle equals the full one, for both
    /// families (the SE kernel's own loop, the linear kernel's default).
    #[test]
    fn gram_contraction_over_one_triangle_equals_the_full_one() {
        let x = Mat::from_fn(23, 2, |i, j| ((i * 5 + j * 7) % 13) as f64 * 0.41 - 2.0);
        let q = Mat::from_fn(23, 23, |i, j| {
            ((i + j) % 7) as f64 * 0.3 - 0.8 + (i * j) as f64 * 1e-3
        });
        let kernels = [
            Kernel::SquaredExponential(SquaredExponential {
                a1: 1.3,
                a2: vec![0.4, 1.9],
            }),
            Kernel::Linear(Linear { a3: 0.7, a4: 0.2 }),
        ];
        for kernel in kernels {
            let k = kernel.gram(x.as_ref());
            let full = kernel.contract_gradient(x.as_ref(), x.as_ref(), k.as_ref(), q.as_ref());
            let lower = kernel.gram_lower(x.as_ref());
            let half = kernel.contract_gradient_gram(x.as_ref(), lower.as_ref(), q.as_ref());
            assert_eq!(full.len(), half.len());
            for (f, h) in full.iter().zip(&half) {
                assert!((f - h).abs() <= 1e-12 * f.abs().max(1.0), "{f} vs {h}");
            }
        }
    }

    #[test]
    fn se_values_match_equation_3() {
        let k = SquaredExponential {
            a1: 2.0,
            a2: vec![0.5, 0.1],
        };
        let a = Mat::from_fn(1, 2, |_, j| [1.0, 2.0][j]);
        let b = Mat::from_fn(1, 2, |_, j| [3.0, -1.0][j]);
        let want = 2.0 * (-(0.5 * 4.0 + 0.1 * 9.0f64)).exp();
        assert!((k.cross(a.as_ref(), b.as_ref())[(0, 0)] - want).abs() < 1e-15);
    }

    #[test]
    fn linear_values_match_equation_4() {
        let k = Linear { a3: 0.3, a4: 2.0 };
        let a = Mat::from_fn(1, 2, |_, j| [1.0, 2.0][j]);
        let b = Mat::from_fn(1, 2, |_, j| [3.0, -1.0][j]);
        assert!((k.cross(a.as_ref(), b.as_ref())[(0, 0)] - (0.3 + 2.0 * 1.0)).abs() < 1e-15);
        assert_eq!(k.diag(a.as_ref()), vec![0.3 + 2.0 * 5.0]);
    }

    #[test]
    fn gradient_contraction_matches_finite_differences() {
        let x = Mat::from_fn(5, 2, |i, j| (i as f64 * 1.3 + j as f64 * 0.7).sin() * 3.0);
        let q = Mat::from_fn(5, 5, |i, j| ((i + 2 * j) as f64 * 0.37).cos());
        for kernel in [
            Kernel::SquaredExponential(SquaredExponential {
                a1: 1.7,
                a2: vec![0.2, 0.05],
            }),
            Kernel::Linear(Linear { a3: 0.4, a4: 0.9 }),
        ] {
            let p = kernel.log_params();
            let kx = kernel.cross(x.as_ref(), x.as_ref());
            let g = kernel.contract_gradient(x.as_ref(), x.as_ref(), kx.as_ref(), q.as_ref());
            for j in 0..p.len() {
                let h = 1e-6;
                let f = |delta: f64| {
                    let mut pp = p.clone();
                    pp[j] += delta;
                    let k = Kernel::from_log_params(kernel.kind(), 2, &pp)
                        .cross(x.as_ref(), x.as_ref());
                    (0..5)
                        .flat_map(|a| (0..5).map(move |b| (a, b)))
                        .map(|(a, b)| q[(a, b)] * k[(a, b)])
                        .sum::<f64>()
                };
                let fd = (f(h) - f(-h)) / (2.0 * h);
                assert!(
                    (fd - g[j]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "param {j}: {fd} vs {}",
                    g[j]
                );
            }
        }
    }
}

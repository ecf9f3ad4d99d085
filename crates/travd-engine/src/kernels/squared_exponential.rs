//! The squared-exponential ARD kernel (method.md eq. 3).

use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::base::normal::exp_nonpositive;
use crate::base::simd::{MulAdd, Unfused};
use crate::kernels::covariance::{CovarianceFunction, feature_columns};

/// eq. 3: `k(x,x') = a1 exp(-(x-x')^T diag(a2) (x-x'))`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SquaredExponential {
    /// Signal variance a1.
    pub a1: f64,
    /// Inverse squared length scales a2, one per feature.
    pub a2: Vec<f64>,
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
    pub(crate) fn scaled_columns(&self, a: MatRef<'_, f64>) -> Vec<Vec<f64>> {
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
    pub(crate) fn fill_column<'a, M: MulAdd>(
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

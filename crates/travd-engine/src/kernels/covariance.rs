//! The interface every covariance function offers a GP (method.md §2),
//! hyperparameters exchanged in log space.

use faer::{Mat, MatRef};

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

/// The feature columns of `a`, contiguous, so the inner loops over them
/// vectorise.
pub(crate) fn feature_columns(a: MatRef<'_, f64>) -> Vec<Vec<f64>> {
    (0..a.ncols())
        .map(|m| (0..a.nrows()).map(|i| a[(i, m)]).collect())
        .collect()
}

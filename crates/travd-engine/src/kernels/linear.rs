//! The linear kernel (method.md eq. 4).

use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::kernels::covariance::CovarianceFunction;

/// eq. 4: `k(x,x') = a3 + a4 x^T x'`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Linear {
    /// Offset variance a3.
    pub a3: f64,
    /// Slope variance a4.
    pub a4: f64,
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

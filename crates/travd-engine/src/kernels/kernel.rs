//! Covariance functions (method.md §2): squared-exponential ARD (eq. 3),
//! linear (eq. 4) and their sum (§2.1, [`LinearSe`]), behind one interface, with hyperparameters exchanged in
//! log space so optimisation is unconstrained in sign.

use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::base::error::{EngineError, Result};
pub use crate::kernels::covariance::CovarianceFunction;
pub use crate::kernels::linear::Linear;
pub use crate::kernels::linear_se::LinearSe;
pub use crate::kernels::squared_exponential::SquaredExponential;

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

/// A kernel of one family; serialises as its bare hyperparameters
/// (`{a1, a2}`, `{a3, a4}` or `{a3, a4, a1, a2}`), the model export's
/// format. Each family refuses the others' fields, so exactly one reads a
/// given form (and the OpenAPI `oneOf` holds: the sum's fields would
/// otherwise satisfy the parts' schemas too).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

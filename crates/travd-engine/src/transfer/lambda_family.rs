//! The family `B(lam) = C - lam^2 G` of a transfer component for every
//! lambda at once (method.md §8): with `C = L L^T` and `L^-1 G L^-T = U D
//! U^T`, `B(lam) = L U (I - lam^2 D) U^T L^T`, so `B(lam)^-1 = W^T (I -
//! lam^2 D)^-1 W` with `W = U^T L^-1`. One factorisation and one symmetric
//! eigendecomposition serve every lambda: cross-validation (`cv.rs`) and
//! the query path (`query.rs`) both use it.

use faer::{Mat, MatRef, Side};

use crate::base::error::{EngineError, Result};
use crate::base::linalg::{Cholesky, a_b, column};

/// `B(lam) = C - lam^2 G` in the spectral form above.
#[derive(Debug, Clone)]
pub struct LambdaFamily {
    chol: Cholesky,
    u: Mat<f64>,
    d: Vec<f64>,
}

impl LambdaFamily {
    /// The family of `c` (symmetric positive definite) and `g` (symmetric).
    pub fn new(c: MatRef<'_, f64>, g: MatRef<'_, f64>) -> Result<Self> {
        let chol = Cholesky::factor(c)?;
        let n = c.nrows();
        // M = L^-1 G L^-T, symmetrised against rounding.
        let x = chol.lower_solve(g);
        let m = chol.lower_solve(x.transpose());
        let m = Mat::from_fn(n, n, |a, b| 0.5 * (m[(a, b)] + m[(b, a)]));
        let eig = m
            .self_adjoint_eigen(Side::Lower)
            .map_err(|_| EngineError::Eigen)?;
        Ok(Self {
            d: (0..n).map(|i| eig.S()[i]).collect(),
            u: eig.U().to_owned(),
            chol,
        })
    }

    /// The eigenvalues `D`: `B(lam)` is positive definite while every
    /// `1 - lam^2 d_k` is positive.
    pub fn d(&self) -> &[f64] {
        &self.d
    }

    /// Jitter the factorisation of `C` needed (0 if none).
    pub fn jitter(&self) -> f64 {
        self.chol.jitter()
    }

    /// `W X = U^T (L^-1 X)`.
    pub fn whiten(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        let z = self.chol.lower_solve(x);
        a_b(self.u.transpose(), z.as_ref())
    }

    /// `W` itself (n x n), for a caller that applies it to a new vector at
    /// every query point: from `L^T W^T = U` by one triangular solve, so no
    /// inverse of `L` is formed.
    pub fn whitening(&self) -> Mat<f64> {
        let mut w_t = self.u.clone();
        self.chol.solve_upper_in_place(w_t.as_mut());
        w_t.transpose().to_owned()
    }

    /// The `eta` with `W^T eta = y`, i.e. `eta = U^T L^T y`: then `x^T y =
    /// (W x)^T eta` for any x, and `B(lam)^-1 r = W^T (I - lam^2 D)^-1 W r`
    /// has coordinates `(I - lam^2 D)^-1 W r` in this sense.
    pub fn coordinates(&self, y: &[f64]) -> Vec<f64> {
        let l_t_y = a_b(self.chol.l().transpose(), column(y).as_ref());
        a_b(self.u.transpose(), l_t_y.as_ref())
            .col(0)
            .iter()
            .copied()
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize, shift: f64) -> Mat<f64> {
        let a = Mat::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 5) as f64 * 0.3 - 0.4);
        let mut c = a_b(a.as_ref(), a.transpose());
        for i in 0..n {
            c[(i, i)] += shift;
        }
        c
    }

    /// `W^T (I - lam^2 D)^-1 W` solves `C - lam^2 G` for several lambda, W
    /// formed equals W applied, and coordinates invert `W^T`.
    #[test]
    fn the_spectral_form_solves_every_member_of_the_family() {
        let n = 6;
        let c = spd(n, 2.0);
        let g = spd(n, 0.1);
        let family = LambdaFamily::new(c.as_ref(), g.as_ref()).expect("factors");
        let w = family.whitening();
        let identity = Mat::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 });
        let applied = family.whiten(identity.as_ref());
        for i in 0..n {
            for j in 0..n {
                assert!((w[(i, j)] - applied[(i, j)]).abs() < 1e-12);
            }
        }
        let r: Vec<f64> = (0..n).map(|i| 0.5 - 0.2 * i as f64).collect();
        let wr = family.whiten(column(&r).as_ref());
        for lambda in [0.0, 0.3, 0.8] {
            let l2 = lambda * lambda;
            let scaled: Vec<f64> = (0..n)
                .map(|k| wr[(k, 0)] / (1.0 - l2 * family.d()[k]))
                .collect();
            let x = a_b(w.transpose(), column(&scaled).as_ref());
            // (C - lam^2 G) x = r
            for i in 0..n {
                let row: f64 = (0..n)
                    .map(|j| (c[(i, j)] - l2 * g[(i, j)]) * x[(j, 0)])
                    .sum();
                assert!((row - r[i]).abs() < 1e-10, "lambda {lambda} row {i}");
            }
        }
        let eta = family.coordinates(&r);
        let back = a_b(w.transpose(), column(&eta).as_ref());
        for i in 0..n {
            assert!((back[(i, 0)] - r[i]).abs() < 1e-10);
        }
    }
}

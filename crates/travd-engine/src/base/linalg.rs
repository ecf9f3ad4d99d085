//! Dense linear algebra for the GP formulas: a Cholesky factor with a
//! recorded jitter fallback, and the solves built on it. faer, sequential:
//! our matrices are small enough that parallelism pays off only across
//! independent factorisations (sources, restarts), never inside one.

use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Accum, Mat, MatMut, MatRef, Par};

use crate::base::error::{EngineError, Result};

/// Jitter multiples of the mean diagonal tried, in order, when a
/// factorisation fails. The first is zero: most matrices need none.
const JITTER_STEPS: [f64; 6] = [0.0, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6];

/// Lower Cholesky factor `L L^T = A + jitter I` of a symmetric positive
/// definite matrix, remembering the jitter that made it succeed.
#[derive(Debug, Clone)]
pub struct Cholesky {
    l: Mat<f64>,
    jitter: f64,
}

impl Cholesky {
    /// Factors `a` (only its lower triangle is read), adding diagonal jitter
    /// only if the plain factorisation fails.
    pub fn factor(a: MatRef<'_, f64>) -> Result<Self> {
        Self::factor_shifted(a, 0.0)
    }

    /// Factors `a + shift I` (only the lower triangle of `a` is read), adding
    /// diagonal jitter beyond the shift only if that fails: a kernel matrix
    /// and its noise without a copy of the sum. The factor is made in place
    /// in its one allocation.
    pub fn factor_shifted(a: MatRef<'_, f64>, shift: f64) -> Result<Self> {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
        let n = a.nrows();
        let mean_diag = (0..n).map(|i| a[(i, i)] + shift).sum::<f64>() / n.max(1) as f64;
        let scale = if mean_diag.is_finite() && mean_diag > 0.0 {
            mean_diag
        } else {
            1.0
        };
        let mut l = Mat::<f64>::zeros(n, n);
        let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(
            n,
            Par::Seq,
            Default::default(),
        ));
        for step in JITTER_STEPS {
            let jitter = step * scale;
            for j in 0..n {
                l.col_mut(j)
                    .subrows_mut(j, n - j)
                    .copy_from(a.col(j).subrows(j, n - j));
                l[(j, j)] += shift + jitter;
            }
            let factored = cholesky_in_place(
                l.as_mut(),
                Default::default(),
                Par::Seq,
                MemStack::new(&mut mem),
                Default::default(),
            );
            if factored.is_ok() && (0..n).all(|i| l[(i, i)].is_finite() && l[(i, i)] > 0.0) {
                // The blocked factorisation uses the upper triangle as
                // scratch.
                for j in 1..n {
                    l.col_mut(j).subrows_mut(0, j).fill(0.0);
                }
                return Ok(Self { l, jitter });
            }
        }
        Err(EngineError::NotPositiveDefinite {
            size: n,
            jitter: JITTER_STEPS[JITTER_STEPS.len() - 1] * scale,
        })
    }

    /// The factor L.
    pub fn l(&self) -> MatRef<'_, f64> {
        self.l.as_ref()
    }

    /// Jitter that was added to the diagonal (0 when none was needed).
    pub fn jitter(&self) -> f64 {
        self.jitter
    }

    /// Matrix size.
    pub fn dim(&self) -> usize {
        self.l.nrows()
    }

    /// log det(A) = 2 sum log L_ii.
    pub fn log_det(&self) -> f64 {
        2.0 * (0..self.dim()).map(|i| self.l[(i, i)].ln()).sum::<f64>()
    }

    /// In place: B <- L^-1 B.
    pub fn solve_lower_in_place(&self, b: MatMut<'_, f64>) {
        solve_lower_triangular_in_place(self.l.as_ref(), b, Par::Seq);
    }

    /// In place: B <- L^-T B.
    pub fn solve_upper_in_place(&self, b: MatMut<'_, f64>) {
        solve_upper_triangular_in_place(self.l.transpose(), b, Par::Seq);
    }

    /// In place: B <- A^-1 B, by two triangular solves.
    pub fn solve_in_place(&self, mut b: MatMut<'_, f64>) {
        solve_lower_triangular_in_place(self.l.as_ref(), b.as_mut(), Par::Seq);
        solve_upper_triangular_in_place(self.l.transpose(), b, Par::Seq);
    }

    /// A^-1 b for one vector.
    pub fn solve_vec(&self, b: &[f64]) -> Vec<f64> {
        let mut m = column(b);
        self.solve_in_place(m.as_mut());
        m.col(0).iter().copied().collect()
    }

    /// L^-1 B as a new matrix.
    pub fn lower_solve(&self, b: MatRef<'_, f64>) -> Mat<f64> {
        let mut m = b.to_owned();
        self.solve_lower_in_place(m.as_mut());
        m
    }

    /// The lower triangle of A^-1 (the diagonal included; above it,
    /// zeros). Only the log marginal likelihood gradient uses this: its
    /// trace terms tr(A^-1 dA) need every entry, not a product with a
    /// vector, and A^-1 is symmetric.
    pub fn inverse_lower(&self) -> Mat<f64> {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::cholesky::llt::inverse;
        let n = self.dim();
        let mut out = Mat::<f64>::zeros(n, n);
        let mut mem = MemBuffer::new(inverse::inverse_scratch::<f64>(n, Par::Seq));
        inverse::inverse(
            out.as_mut(),
            self.l.as_ref(),
            Par::Seq,
            MemStack::new(&mut mem),
        );
        out
    }
}

/// A one-column matrix holding `v`.
pub fn column(v: &[f64]) -> Mat<f64> {
    Mat::from_fn(v.len(), 1, |i, _| v[i])
}

/// A^T B.
pub fn at_b(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(a.ncols(), b.ncols());
    matmul(
        out.as_mut(),
        Accum::Replace,
        a.transpose(),
        b,
        1.0,
        Par::Seq,
    );
    out
}

/// A B.
pub fn a_b(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(a.nrows(), b.ncols());
    matmul(out.as_mut(), Accum::Replace, a, b, 1.0, Par::Seq);
    out
}

/// A^T v for a vector v.
pub fn mat_t_vec(a: MatRef<'_, f64>, v: &[f64]) -> Vec<f64> {
    (0..a.ncols())
        .map(|j| a.col(j).iter().zip(v).map(|(x, y)| x * y).sum())
        .collect()
}

/// Sum of squares of each column of A.
pub fn column_sq_norms(a: MatRef<'_, f64>) -> Vec<f64> {
    (0..a.ncols())
        .map(|j| a.col(j).iter().map(|x| x * x).sum())
        .collect()
}

/// Dot product.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A v for a vector v.
    fn mat_vec(a: MatRef<'_, f64>, v: &[f64]) -> Vec<f64> {
        (0..a.nrows())
            .map(|i| (0..a.ncols()).map(|j| a[(i, j)] * v[j]).sum())
            .collect()
    }

    fn spd(n: usize) -> Mat<f64> {
        let b = Mat::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 / 11.0 - 0.4);
        let mut a = at_b(b.as_ref(), b.as_ref());
        for i in 0..n {
            a[(i, i)] += 0.5;
        }
        a
    }

    #[test]
    fn solve_reproduces_right_hand_side() {
        let a = spd(6);
        let chol = Cholesky::factor(a.as_ref()).unwrap();
        assert_eq!(chol.jitter(), 0.0);
        let b: Vec<f64> = (0..6).map(|i| i as f64 - 2.5).collect();
        let x = chol.solve_vec(&b);
        let back = mat_vec(a.as_ref(), &x);
        for (u, v) in back.iter().zip(&b) {
            assert!((u - v).abs() < 1e-12);
        }
        let lower = chol.inverse_lower();
        let inv = Mat::from_fn(6, 6, |i, j| lower[(i.max(j), i.min(j))]);
        for j in 1..6 {
            assert!(
                (0..j).all(|i| lower[(i, j)] == 0.0),
                "only the lower triangle"
            );
        }
        let eye = a_b(a.as_ref(), inv.as_ref());
        for i in 0..6 {
            for j in 0..6 {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((eye[(i, j)] - want).abs() < 1e-10);
            }
        }
    }

    /// A shifted factor is the factor of the sum, and leaves the upper
    /// triangle of L zero.
    #[test]
    fn shifted_factor_is_the_factor_of_the_sum() {
        let a = spd(9);
        let shifted = Cholesky::factor_shifted(a.as_ref(), 0.7).unwrap();
        let sum = Mat::from_fn(9, 9, |i, j| a[(i, j)] + if i == j { 0.7 } else { 0.0 });
        let plain = Cholesky::factor(sum.as_ref()).unwrap();
        assert_eq!(shifted.jitter(), 0.0);
        for j in 0..9 {
            for i in 0..9 {
                assert!((shifted.l()[(i, j)] - plain.l()[(i, j)]).abs() < 1e-14);
                if i < j {
                    assert_eq!(shifted.l()[(i, j)], 0.0);
                }
            }
        }
    }

    #[test]
    fn singular_matrix_is_factored_with_recorded_jitter() {
        // Rank one: v v^T is positive semi-definite, singular.
        let v = [1.0, 2.0, 3.0];
        let a = Mat::from_fn(3, 3, |i, j| v[i] * v[j]);
        let chol = Cholesky::factor(a.as_ref()).unwrap();
        assert!(chol.jitter() > 0.0);
    }

    #[test]
    fn indefinite_matrix_is_refused() {
        let a = Mat::from_fn(2, 2, |i, j| if i == j { -1.0 } else { 0.0 });
        assert!(matches!(
            Cholesky::factor(a.as_ref()),
            Err(EngineError::NotPositiveDefinite { size: 2, .. })
        ));
    }
}

//! A fixed set of basis functions evaluated at one point at a time: the
//! query path's form of `cross(A, x)` (method.md §8.1), with everything
//! that depends on `A` alone prepared once, so a point costs its
//! arithmetic and no allocation.

use faer::MatRef;

use crate::base::simd::MulAdd;
use crate::kernels::kernel::Kernel;
use crate::kernels::linear::Linear;
use crate::kernels::squared_exponential::SquaredExponential;

/// `psi(x)` for a fixed basis: the kernel against fixed inputs, `k(a_i, x)`
/// for each row `a_i` of `A` (an exact GP's training inputs, a sparse
/// GP's inducing inputs, the target inputs), or the linear kernel's weight
/// space `[sqrt(a3), sqrt(a4) x]` (§9).
///
/// No variant holds another `PointBasis`: [`Self::fill`] must not be
/// recursive, or it could not be inlined into the AVX2 copy of the query
/// loop (`simd::vectorized`) and its fused multiply-adds would run as
/// libm's software `fma`, several times the whole query's work.
#[derive(Debug, Clone)]
pub enum PointBasis {
    /// eq. 3 against `A`.
    SquaredExponential(SeBasis),
    /// eq. 4 against `A`.
    Linear {
        /// The kernel.
        kernel: Linear,
        /// The feature columns of `A`, contiguous.
        columns: Vec<Vec<f64>>,
    },
    /// eq. 4 + eq. 3 against `A`: the SE part, then the line added entry
    /// by entry.
    LinearSe {
        /// The SE part.
        se: SeBasis,
        /// The linear part.
        linear: Linear,
        /// The feature columns of `A`, contiguous.
        columns: Vec<Vec<f64>>,
    },
    /// The linear kernel's weight space.
    LinearWeights(LineWeights),
    /// `linear_se`'s sparse basis: the line's weights, then the departure
    /// (eq. 3) against inducing inputs.
    LineAndInducing {
        /// The line's weight space.
        line: LineWeights,
        /// The departure against the inducing inputs.
        departure: SeBasis,
    },
}

/// eq. 3 against `A`: each feature column of `A` pre-scaled by
/// `sqrt(a2)`, as [`SquaredExponential`]'s `cross` scales it.
#[derive(Debug, Clone)]
pub struct SeBasis {
    /// The kernel.
    kernel: SquaredExponential,
    /// Column k of `A` times `sqrt(a2_k)`.
    scaled: Vec<Vec<f64>>,
    /// `sqrt(a2_k)`.
    scale: Vec<f64>,
}

impl SeBasis {
    fn new(kernel: &SquaredExponential, a: MatRef<'_, f64>) -> Self {
        Self {
            scaled: kernel.scaled_columns(a),
            scale: kernel.a2.iter().map(|w| w.sqrt()).collect(),
            kernel: kernel.clone(),
        }
    }

    fn len(&self) -> usize {
        self.scaled.first().map_or(0, Vec::len)
    }

    #[inline(always)]
    fn fill<M: MulAdd>(&self, x: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        let features = self
            .scaled
            .iter()
            .zip(&self.scale)
            .zip(x)
            .map(|((ak, s), xk)| (ak.as_slice(), xk * s));
        self.kernel.fill_column::<M>(out, features);
    }
}

/// The linear kernel's weight space on `dim` features:
/// `[sqrt(a3), sqrt(a4) x]`.
#[derive(Debug, Clone)]
pub struct LineWeights {
    /// `sqrt(a3)`.
    offset: f64,
    /// `sqrt(a4)`.
    slope: f64,
    /// Number of features.
    dim: usize,
}

impl LineWeights {
    fn new(kernel: &Linear, dim: usize) -> Self {
        Self {
            offset: kernel.a3.sqrt(),
            slope: kernel.a4.sqrt(),
            dim,
        }
    }

    fn len(&self) -> usize {
        self.dim + 1
    }

    #[inline(always)]
    fn fill(&self, x: &[f64], out: &mut [f64]) {
        out[0] = self.offset;
        for (o, xk) in out[1..].iter_mut().zip(x) {
            *o = self.slope * xk;
        }
    }
}

impl PointBasis {
    /// `k(a_i, .)` for the rows of `a`.
    pub fn kernel_against(kernel: &Kernel, a: MatRef<'_, f64>) -> Self {
        match kernel {
            Kernel::SquaredExponential(k) => Self::SquaredExponential(SeBasis::new(k, a)),
            Kernel::Linear(k) => Self::Linear {
                kernel: k.clone(),
                columns: columns_of(a),
            },
            Kernel::LinearSe(k) => Self::LinearSe {
                se: SeBasis::new(&k.se(), a),
                linear: k.linear(),
                columns: columns_of(a),
            },
        }
    }

    /// The weight-space basis of `kernel` on `dim` features.
    pub fn linear_weights(kernel: &Linear, dim: usize) -> Self {
        Self::LinearWeights(LineWeights::new(kernel, dim))
    }

    /// `linear_se`'s sparse basis on `dim` features: the line's weights,
    /// then the departure `se` against the rows of `inducing`.
    pub fn line_and_inducing(
        line: &Linear,
        se: &SquaredExponential,
        inducing: MatRef<'_, f64>,
    ) -> Self {
        Self::LineAndInducing {
            line: LineWeights::new(line, inducing.ncols()),
            departure: SeBasis::new(se, inducing),
        }
    }

    /// Number of basis functions.
    pub fn len(&self) -> usize {
        match self {
            Self::SquaredExponential(se) | Self::LinearSe { se, .. } => se.len(),
            Self::Linear { columns, .. } => columns.first().map_or(0, Vec::len),
            Self::LinearWeights(line) => line.len(),
            Self::LineAndInducing { line, departure } => line.len() + departure.len(),
        }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `out <- psi(x)` for the point `x` (one value per feature); `out`
    /// has [`Self::len`] entries. With [`Unfused`] multiply-adds, the same
    /// arithmetic as the batch forms (`CovarianceFunction::cross`,
    /// `Basis::features`), entry for entry.
    ///
    /// [`Unfused`]: crate::base::simd::Unfused
    #[inline(always)]
    pub fn fill<M: MulAdd>(&self, x: &[f64], out: &mut [f64]) {
        match self {
            Self::SquaredExponential(se) => se.fill::<M>(x, out),
            Self::Linear { kernel, columns } => {
                out.fill(0.0);
                for (ak, xk) in columns.iter().zip(x) {
                    for (o, a) in out.iter_mut().zip(ak) {
                        *o = M::mul_add(*a, *xk, *o);
                    }
                }
                for o in out.iter_mut() {
                    *o = M::mul_add(kernel.a4, *o, kernel.a3);
                }
            }
            Self::LinearSe {
                se,
                linear,
                columns,
            } => {
                se.fill::<M>(x, out);
                for (i, o) in out.iter_mut().enumerate() {
                    let mut dot = 0.0;
                    for (ak, xk) in columns.iter().zip(x) {
                        dot = M::mul_add(ak[i], *xk, dot);
                    }
                    *o += M::mul_add(linear.a4, dot, linear.a3);
                }
            }
            Self::LinearWeights(line) => line.fill(x, out),
            Self::LineAndInducing { line, departure } => {
                let (head, tail) = out.split_at_mut(line.len());
                line.fill(x, head);
                departure.fill::<M>(x, tail);
            }
        }
    }
}

impl Kernel {
    /// `k(x, x)` at one point (the batch form is `diag`).
    pub fn variance_at(&self, x: &[f64]) -> f64 {
        match self {
            Self::SquaredExponential(k) => k.a1,
            Self::Linear(k) => k.a3 + k.a4 * x.iter().map(|v| v.powi(2)).sum::<f64>(),
            Self::LinearSe(k) => k.a1 + k.a3 + k.a4 * x.iter().map(|v| v.powi(2)).sum::<f64>(),
        }
    }
}

/// The columns of `a`, contiguous.
fn columns_of(a: MatRef<'_, f64>) -> Vec<Vec<f64>> {
    (0..a.ncols())
        .map(|j| (0..a.nrows()).map(|i| a[(i, j)]).collect())
        .collect()
}

#[cfg(test)]
mod tests {
    use faer::Mat;

    use super::*;
    use crate::base::simd::Unfused;
    use crate::kernels::covariance::CovarianceFunction;
    use crate::kernels::linear_se::LinearSe;

    /// One point at a time gives the batch kernel's columns to the bit, for
    /// both families on two features, and the prior variance its diagonal.
    #[test]
    fn a_point_at_a_time_equals_the_batch_kernel_to_the_bit() {
        let a = Mat::from_fn(7, 2, |i, j| 0.3 * i as f64 - 1.7 * j as f64 + 0.11);
        let z = Mat::from_fn(5, 2, |i, j| 2.0 - 0.9 * i as f64 + 0.4 * j as f64);
        let kernels = [
            Kernel::SquaredExponential(SquaredExponential {
                a1: 1.3,
                a2: vec![0.7, 2.1],
            }),
            Kernel::Linear(Linear { a3: 0.2, a4: 1.9 }),
            Kernel::LinearSe(LinearSe {
                a3: 0.2,
                a4: 1.9,
                a1: 1.3,
                a2: vec![0.7, 2.1],
            }),
        ];
        for kernel in &kernels {
            let batch = kernel.cross(a.as_ref(), z.as_ref());
            let diag = kernel.diag(z.as_ref());
            let basis = PointBasis::kernel_against(kernel, a.as_ref());
            assert_eq!(basis.len(), 7);
            let mut out = vec![f64::NAN; 7];
            for j in 0..z.nrows() {
                let x = [z[(j, 0)], z[(j, 1)]];
                basis.fill::<Unfused>(&x, &mut out);
                for (i, o) in out.iter().enumerate() {
                    assert_eq!(
                        o.to_bits(),
                        batch[(i, j)].to_bits(),
                        "{kernel:?} ({i}, {j})"
                    );
                }
                assert_eq!(kernel.variance_at(&x).to_bits(), diag[j].to_bits());
            }
        }
    }

    /// `linear_se`'s sparse basis one point at a time is the sparse GP's
    /// batch features to the bit: the line's weights, then the departure.
    #[test]
    fn the_line_and_inducing_basis_equals_the_sparse_features_to_the_bit() {
        use crate::gp::sparse::Basis;
        let inducing = Mat::from_fn(4, 2, |i, j| 0.5 * i as f64 - 0.8 * j as f64 + 0.3);
        let z = Mat::from_fn(5, 2, |i, j| 1.5 - 0.7 * i as f64 + 0.2 * j as f64);
        let kernel = Kernel::LinearSe(LinearSe {
            a3: 0.4,
            a4: 1.1,
            a1: 0.9,
            a2: vec![1.6, 0.3],
        });
        let sparse = Basis::LineAndInducing(inducing);
        let batch = sparse.features(&kernel, z.as_ref());
        let basis = sparse.point_basis(&kernel, 2);
        assert_eq!(basis.len(), 3 + 4);
        assert_eq!(batch.nrows(), basis.len());
        let mut out = vec![f64::NAN; basis.len()];
        for j in 0..z.nrows() {
            basis.fill::<Unfused>(&[z[(j, 0)], z[(j, 1)]], &mut out);
            for (i, o) in out.iter().enumerate() {
                assert_eq!(o.to_bits(), batch[(i, j)].to_bits(), "({i}, {j})");
            }
        }
    }

    #[test]
    fn the_weight_space_basis_is_offset_then_scaled_features() {
        let basis = PointBasis::linear_weights(&Linear { a3: 4.0, a4: 9.0 }, 2);
        let mut out = [0.0; 3];
        basis.fill::<Unfused>(&[0.5, -2.0], &mut out);
        assert_eq!(out, [2.0, 1.5, -6.0]);
    }
}

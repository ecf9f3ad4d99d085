//! A target held in m basis functions of its inputs (method.md §8.3):
//! `phi(x) = L_P^-1 psi(x)` over inducing inputs chosen among the
//! target's, `K ~ Phi Phi^T`, and the covariance the source explains
//! fitted as `G ~ Phi M Phi^T`. The CV of a large target and the model
//! conditioned on it (§8.4) both work in this form.

use faer::{Mat, MatRef, Side};

use crate::base::error::{EngineError, Result};
use crate::base::linalg::{Cholesky, a_b, at_b};
use crate::gp::exact::GpModel;
use crate::gp::sparse::Basis;
use crate::hyper::sparse::choose_inducing;
use crate::kernels::covariance::CovarianceFunction;
use crate::kernels::point_basis::PointBasis;

/// Inducing inputs of the target basis (every distinct target input when
/// there are no more).
pub const TARGET_INDUCING: usize = 64;

/// Seed of the inducing inputs' choice: the basis is a function of the
/// target inputs alone.
const INDUCING_SEED: u64 = 0x7a11;

/// Relative eigenvalue below which a direction of a normal matrix counts
/// as absent (a pseudo-inverse, not an inverse).
const PINV_CUTOFF: f64 = 1e-12;

/// The target inputs a basis is built on: its inducing inputs and the
/// fitting set of `N` (twice the inducing inputs, §8.3), chosen once per
/// target and shared by every source's basis.
#[derive(Debug, Clone)]
pub struct TargetPoints {
    inducing: Mat<f64>,
    fit: Mat<f64>,
}

impl TargetPoints {
    /// The points of target inputs `x_t`, by §9.1's k-means++.
    pub fn of(x_t: MatRef<'_, f64>) -> Self {
        Self {
            inducing: choose_inducing(x_t, TARGET_INDUCING, INDUCING_SEED),
            fit: choose_inducing(x_t, 2 * TARGET_INDUCING, INDUCING_SEED.wrapping_add(1)),
        }
    }

    /// The inducing inputs.
    pub fn inducing(&self) -> MatRef<'_, f64> {
        self.inducing.as_ref()
    }
}

/// One source's view of the target through its basis.
#[derive(Debug, Clone)]
pub struct BasisForm {
    basis: Basis,
    chol_p: Cholesky,
    /// `Phi^T`: m x n_T, the column `phi_j` per target input.
    phi: Mat<f64>,
    /// `P = Phi^T Phi` over every target input.
    p: Mat<f64>,
    /// `N` (m x r) of `V_T^T ~ Phi N`, `V` in the source's query-factor
    /// directions (§8.1), so `G ~ Phi M Phi^T` with `M = N N^T` and, at
    /// any point, `G(X_T, x) ~ Phi N V_x`.
    n: Mat<f64>,
    /// `M = N N^T`.
    m: Mat<f64>,
    /// `k(x_j, x_j)` and the exact `G_jj` at the target inputs.
    k_diag: Vec<f64>,
    g_diag: Vec<f64>,
}

/// The final model's spectral pieces at one target noise s2 (§8.4): with
/// `P = Phi^T Phi = V diag(e) V^T`, `T = P (P + s2 I)^-1 = V diag(e / (e +
/// s2)) V^T`, `N^T T N = Q diag(d) Q^T` and `W = T N Q`.
#[derive(Debug, Clone)]
pub struct ModelSpectrum {
    /// `T^(1/2)` (m x m).
    pub t_half: Mat<f64>,
    /// `(P + s2 I)^-1` (m x m).
    pub p_shifted_inverse: Mat<f64>,
    /// `W` (m x r).
    pub w: Mat<f64>,
    /// `Q` (r x r).
    pub q: Mat<f64>,
    /// `d`.
    pub d: Vec<f64>,
}

impl BasisForm {
    /// The basis of `source`'s kernel over `inducing`, for target inputs
    /// `x_t`; `g_diag` is the exact `G_jj` of each target input.
    pub fn new(
        source: &GpModel,
        x_t: MatRef<'_, f64>,
        points: &TargetPoints,
        g_diag: Vec<f64>,
    ) -> Result<Self> {
        let kernel = source.kernel();
        let d = x_t.ncols();
        let basis = Basis::for_kernel(kernel.kind(), || points.inducing.clone());
        basis.validate(kernel, d)?;
        let size = basis.size(d);
        let chol_p = Cholesky::factor(basis.prior(kernel, 0.0, size).as_ref())?;
        let phi = chol_p.lower_solve(basis.features(kernel, x_t).as_ref());
        let n = source_block(source, &basis, &chol_p, points.fit.as_ref())?;
        let m = symmetric(a_b(n.as_ref(), n.transpose()));
        let p = symmetric(a_b(phi.as_ref(), phi.transpose()));
        Ok(Self {
            k_diag: kernel.diag(x_t),
            g_diag,
            basis,
            chol_p,
            phi,
            p,
            n,
            m,
        })
    }

    /// Number of basis functions m.
    pub fn size(&self) -> usize {
        self.phi.nrows()
    }

    /// Jitter the basis prior's factorisation needed (0 if none).
    pub fn jitter(&self) -> f64 {
        self.chol_p.jitter()
    }

    /// `Phi^T` (m x n_T).
    pub fn phi(&self) -> MatRef<'_, f64> {
        self.phi.as_ref()
    }

    /// `P = Phi^T Phi` over every target input.
    pub fn p(&self) -> MatRef<'_, f64> {
        self.p.as_ref()
    }

    /// `M`.
    pub fn m(&self) -> MatRef<'_, f64> {
        self.m.as_ref()
    }

    /// `N`.
    pub fn n(&self) -> MatRef<'_, f64> {
        self.n.as_ref()
    }

    /// `k(x_j, x_j)` at the target inputs.
    pub fn k_diag(&self) -> &[f64] {
        &self.k_diag
    }

    /// The exact `G_jj` at the target inputs.
    pub fn g_diag(&self) -> &[f64] {
        &self.g_diag
    }

    /// `phi(x)` for each row of `x` (m x n_x) under `source`'s kernel.
    pub fn features(&self, source: &GpModel, x: MatRef<'_, f64>) -> Mat<f64> {
        self.chol_p
            .lower_solve(self.basis.features(source.kernel(), x).as_ref())
    }

    /// `psi(.)`, one point at a time (the query path's form).
    pub fn point_basis(&self, source: &GpModel) -> PointBasis {
        self.basis.point_basis(source.kernel(), source.dim())
    }

    /// `X L_P^-1` for `x` (rows of length m), by one triangular solve:
    /// `(X L_P^-1)^T = L_P^-T X^T`.
    pub fn times_lower_inverse(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        let mut t = x.transpose().to_owned();
        self.chol_p.solve_upper_in_place(t.as_mut());
        t.transpose().to_owned()
    }

    /// The final model's spectrum over every target input at target noise
    /// `noise_t` (normalised units).
    pub fn model_spectrum(&self, noise_t: f64) -> Result<ModelSpectrum> {
        let size = self.size();
        let eig = self
            .p
            .self_adjoint_eigen(Side::Lower)
            .map_err(|_| EngineError::Eigen)?;
        let v = eig.U();
        let e: Vec<f64> = (0..size).map(|i| eig.S()[i].max(0.0)).collect();
        let with = |f: &dyn Fn(f64) -> f64| {
            let scaled = Mat::from_fn(size, size, |r, c| v[(r, c)] * f(e[c]));
            symmetric(a_b(scaled.as_ref(), v.transpose()))
        };
        let t = with(&|e| e / (e + noise_t));
        let t_half = with(&|e| (e / (e + noise_t)).sqrt());
        let p_shifted_inverse = with(&|e| 1.0 / (e + noise_t));
        let half_n = a_b(t_half.as_ref(), self.n.as_ref());
        let inner = symmetric(at_b(half_n.as_ref(), half_n.as_ref()))
            .self_adjoint_eigen(Side::Lower)
            .map_err(|_| EngineError::Eigen)?;
        let r = self.n.ncols();
        let q = inner.U().to_owned();
        let w = a_b(a_b(t.as_ref(), self.n.as_ref()).as_ref(), q.as_ref());
        Ok(ModelSpectrum {
            t_half,
            p_shifted_inverse,
            w,
            q,
            d: (0..r).map(|i| inner.S()[i]).collect(),
        })
    }
}

/// `N` with `V(x) ~ N^T phi(x)` on the target's inputs: the least-squares
/// fit `N = Phi_F^+ V_F^T` on the fitting set F chosen among the target
/// inputs, `V_F` the source's query-factor projection there (§8.1), so
/// `V_F^T V_F` is the covariance the source explains.
fn source_block(
    source: &GpModel,
    basis: &Basis,
    chol_p: &Cholesky,
    fit: MatRef<'_, f64>,
) -> Result<Mat<f64>> {
    let m = basis.size(fit.ncols());
    let v_f = a_b(
        source.query_factor()?.as_ref(),
        source.basis_features(fit).as_ref(),
    );
    // A = Phi_F^T (m x |F|); Phi_F^+ = (A A^T)^+ A.
    let a = chol_p.lower_solve(basis.features(source.kernel(), fit).as_ref());
    let normal = symmetric(a_b(a.as_ref(), a.transpose()));
    let eig = normal
        .self_adjoint_eigen(Side::Lower)
        .map_err(|_| EngineError::Eigen)?;
    let top = (0..m).map(|i| eig.S()[i]).fold(0.0f64, f64::max);
    let inv: Vec<f64> = (0..m)
        .map(|i| {
            let s = eig.S()[i];
            if s > PINV_CUTOFF * top { 1.0 / s } else { 0.0 }
        })
        .collect();
    let u = eig.U();
    let ut_a = at_b(u, a.as_ref());
    let scaled = Mat::from_fn(m, ut_a.ncols(), |r, c| inv[r] * ut_a[(r, c)]);
    let pinv = a_b(u, scaled.as_ref());
    Ok(a_b(pinv.as_ref(), v_f.transpose()))
}

/// `(X + X^T) / 2`, against rounding.
pub(crate) fn symmetric(x: Mat<f64>) -> Mat<f64> {
    Mat::from_fn(x.nrows(), x.ncols(), |a, b| 0.5 * (x[(a, b)] + x[(b, a)]))
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::base::data::Dataset;
    use crate::base::rng::SeededRng;
    use crate::hyper::fit::fit_gpr;
    use crate::hyper::options::FitOptions;
    use crate::kernels::kernel::KernelKind;
    use crate::transfer::prior::TransferPrior;

    fn curve(rng: &mut SeededRng, n: usize, lo: f64, hi: f64, mid: f64) -> Dataset {
        let rows: Vec<Vec<f64>> = (0..n).map(|_| vec![rng.uniform_in(lo, hi)]).collect();
        let y: Vec<f64> = rows
            .iter()
            .map(|r| 1.0 / (1.0 + (-(r[0] - mid) / 3.0).exp()) + 0.04 * rng.normal())
            .collect();
        Dataset::new(&rows, &y).expect("valid")
    }

    /// A component conditioned over the basis predicts what the exact one
    /// does: 500 target samples on gentle slopes, means within 1e-3 of a
    /// predictive sd and variances within 1e-4 from inside the data to far
    /// beyond it (-4 to 40 degrees), the joint covariance likewise, under
    /// each kernel family.
    #[test]
    fn a_component_over_the_basis_predicts_as_the_exact_one() {
        for (kind, seed) in [
            (KernelKind::SquaredExponential, 1),
            (KernelKind::LinearSe, 2),
            (KernelKind::Linear, 3),
        ] {
            let mut rng = SeededRng::new(seed);
            let source = curve(&mut rng, 150, 0.0, 28.0, 13.0);
            let target = curve(&mut rng, 500, -2.0, 8.0, 14.0);
            let (model, _) = fit_gpr(source, kind, &FitOptions::default()).expect("fits");
            let model = Arc::new(model);
            let exact = TransferPrior::exact(model.clone(), target.x()).expect("exact");
            let basis = TransferPrior::new(model, target.x()).expect("basis");
            assert!(basis.basis_form().is_some() && exact.basis_form().is_none());
            let x = Mat::from_fn(23, 1, |i, _| -4.0 + 2.0 * i as f64);
            for lambda in [0.0, 0.8, 0.97] {
                let want = exact.condition(lambda, 0.04, target.y()).expect("exact");
                let got = basis.condition(lambda, 0.04, target.y()).expect("basis");
                let (w, g) = (
                    want.predict(x.as_ref()).unwrap(),
                    got.predict(x.as_ref()).unwrap(),
                );
                for i in 0..x.nrows() {
                    assert!(
                        (w.mean[i] - g.mean[i]).abs() < 1e-3 * w.variance[i].sqrt(),
                        "{kind:?} lambda {lambda} mean at {}: {} vs {}",
                        x[(i, 0)],
                        w.mean[i],
                        g.mean[i]
                    );
                    let rel = (w.latent_variance[i] - g.latent_variance[i]).abs()
                        / w.latent_variance[i].max(1e-8);
                    assert!(
                        rel < 1e-4,
                        "{kind:?} lambda {lambda} variance at {}: {} vs {}",
                        x[(i, 0)],
                        w.latent_variance[i],
                        g.latent_variance[i]
                    );
                }
                let (wj, gj) = (
                    want.predict_joint(x.as_ref()).unwrap(),
                    got.predict_joint(x.as_ref()).unwrap(),
                );
                let (wc, gc) = (&wj.latent_covariance, &gj.latent_covariance);
                for i in 0..x.nrows() {
                    for j in 0..x.nrows() {
                        let scale = (wc[(i, i)] * wc[(j, j)]).sqrt().max(1e-8);
                        assert!(
                            (wc[(i, j)] - gc[(i, j)]).abs() < 1e-4 * scale,
                            "{kind:?} lambda {lambda} covariance ({i}, {j})"
                        );
                    }
                }
            }
        }
    }
}

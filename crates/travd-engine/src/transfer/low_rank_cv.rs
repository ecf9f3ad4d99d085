//! Cross-validated densities of one transfer component over a target
//! basis (method.md §8.3): the target prior `K - lam^2 G` of §8 seen
//! through m basis functions of the target inputs, so that each
//! (source, sigma_T, fold) costs one m x m eigendecomposition and each
//! lambda O(n_H m), whatever the number of target samples.
//!
//! With `phi(x) = L_P^-1 psi(x)` (the sparse sources' basis of §9.1 over
//! inducing inputs chosen among the target's, `K ~ Phi Phi^T`) and
//! `G ~ Phi M Phi^T`, the residual `f_T - lam mu_S` is `phi^T w`,
//! `w ~ N(0, S)`, `S = I - lam^2 M`: Bayesian linear regression whose
//! training data enter only through `P_R = Phi_R^T Phi_R` and
//! `Phi_R^T y_R`, `Phi_R^T mu0_R`.

use std::sync::Arc;

use faer::{Mat, MatRef, Side};

use crate::base::error::{EngineError, Result};
use crate::base::linalg::{a_b, at_b, mat_t_vec};
use crate::base::simd::{MulAdd, Vectorizable, vectorized};
use crate::transfer::basis_form::{BasisForm, TARGET_INDUCING, TargetPoints, symmetric};
use crate::transfer::folds::{effective_folds, split};
use crate::transfer::prior::{SCALE_FLOOR, TransferPrior};

/// Target sets with more samples than this are cross-validated over a
/// basis; up to it, where the basis would hold every target input and save
/// nothing, exactly (§8).
pub const EXACT_CV_LIMIT: usize = TARGET_INDUCING;

/// What one fold keeps for every sigma_T: `P_R = V diag(e) V^T` and the
/// basis-side vectors rotated by `V^T`.
#[derive(Debug, Clone)]
struct BasisFold {
    held_out: Vec<usize>,
    e: Vec<f64>,
    /// `V^T M V`.
    vmv: Mat<f64>,
    /// `V^T phi_h`, `V^T M phi_h` per held-out point (m x n_H).
    v_phi: Mat<f64>,
    v_mphi: Mat<f64>,
    /// `V^T t_y`, `V^T t_0`, `V^T M t_y`, `V^T M t_0`, with
    /// `t_y = Phi_R^T y_R`, `t_0 = Phi_R^T mu0_R`.
    v_t: [Vec<f64>; 4],
    /// Per held-out point `phi_h^T t_y`, `phi_h^T t_0`, `phi_h^T M t_y`,
    /// `phi_h^T M t_0`.
    phi_t: Vec<[f64; 4]>,
}

/// One source's target basis with the folds' sufficient statistics:
/// everything of the low-rank CV that does not depend on sigma_T.
#[derive(Debug, Clone)]
pub struct TargetBasis {
    form: Arc<BasisForm>,
    folds: Vec<BasisFold>,
    mu0: Vec<f64>,
}

impl TargetBasis {
    /// The basis of `prior`'s source kernel over `points` (the prior's own
    /// when it holds the target in a basis), for target
    /// outputs `y_t` (physical) and `k` folds.
    pub fn new(
        prior: &TransferPrior,
        points: &TargetPoints,
        y_t: &[f64],
        k: usize,
    ) -> Result<Self> {
        let n = y_t.len();
        let k = effective_folds(n, k)?;
        let source = prior.source();
        let form = match prior.basis_form() {
            Some(form) => Arc::clone(form),
            None => Arc::new(BasisForm::new(source, prior.x_t(), points, prior.g_diag())?),
        };
        let m = form.size();
        // Phi^T: m x n_T, one column phi_j per target input.
        let phi = form.phi();
        let m_mat = form.m();
        let m_phi = a_b(m_mat, phi);
        let norm = source.normalization();
        let y: Vec<f64> = y_t.iter().map(|&v| norm.forward(v)).collect();
        let mu0 = prior.mu0();
        let p_all = form.p();
        let mut folds = Vec::with_capacity(k);
        for f in 0..k {
            crate::base::cancel::check()?;
            let (train, held_out) = split(n, k, f);
            let phi_h = Mat::from_fn(m, held_out.len(), |r, h| phi[(r, held_out[h])]);
            let mphi_h = Mat::from_fn(m, held_out.len(), |r, h| m_phi[(r, held_out[h])]);
            let p_h = a_b(phi_h.as_ref(), phi_h.transpose());
            let p_r = Mat::from_fn(m, m, |a, b| {
                0.5 * (p_all[(a, b)] - p_h[(a, b)] + p_all[(b, a)] - p_h[(b, a)])
            });
            let eig = p_r
                .self_adjoint_eigen(Side::Lower)
                .map_err(|_| EngineError::Eigen)?;
            let v = eig.U().to_owned();
            let e: Vec<f64> = (0..m).map(|i| eig.S()[i].max(0.0)).collect();
            let sum_over = |w: &[f64]| -> Vec<f64> {
                (0..m)
                    .map(|r| train.iter().map(|&j| phi[(r, j)] * w[j]).sum())
                    .collect()
            };
            let t_y = sum_over(&y);
            let t_0 = sum_over(mu0);
            let mt_y = mat_t_vec(m_mat, &t_y);
            let mt_0 = mat_t_vec(m_mat, &t_0);
            let rotate = |x: &[f64]| mat_t_vec(v.as_ref(), x);
            let phi_t = (0..held_out.len())
                .map(|h| {
                    let dot = |a: &[f64]| (0..m).map(|r| phi_h[(r, h)] * a[r]).sum::<f64>();
                    [dot(&t_y), dot(&t_0), dot(&mt_y), dot(&mt_0)]
                })
                .collect();
            folds.push(BasisFold {
                vmv: symmetric(at_b(v.as_ref(), a_b(m_mat, v.as_ref()).as_ref())),
                v_phi: at_b(v.as_ref(), phi_h.as_ref()),
                v_mphi: at_b(v.as_ref(), mphi_h.as_ref()),
                v_t: [rotate(&t_y), rotate(&t_0), rotate(&mt_y), rotate(&mt_0)],
                phi_t,
                e,
                held_out,
            });
        }
        Ok(Self {
            form,
            folds,
            mu0: mu0.to_vec(),
        })
    }

    /// The folds at target noise `noise_t` (normalised units): per fold one
    /// m x m eigendecomposition of `D V^T M V D`, `D = diag(sqrt(e / (e +
    /// s2)))`, whose eigenvectors Q give `F = Q^T D V^T`.
    pub(crate) fn at_noise(&self, noise_t: f64) -> Result<Vec<LowRankFold>> {
        self.folds
            .iter()
            .map(|fold| {
                let m = fold.e.len();
                let scale: Vec<f64> = fold.e.iter().map(|&e| (e / (e + noise_t)).sqrt()).collect();
                let k_sigma = Mat::from_fn(m, m, |a, b| scale[a] * fold.vmv[(a, b)] * scale[b]);
                let eig = k_sigma
                    .self_adjoint_eigen(Side::Lower)
                    .map_err(|_| EngineError::Eigen)?;
                let q = eig.U();
                // F X = Q^T (D (V^T X)).
                let apply = |x: MatRef<'_, f64>| {
                    let scaled = Mat::from_fn(m, x.ncols(), |r, c| scale[r] * x[(r, c)]);
                    at_b(q, scaled.as_ref())
                };
                let apply_vec = |x: &[f64]| -> Vec<f64> {
                    let scaled: Vec<f64> = x.iter().zip(&scale).map(|(a, s)| a * s).collect();
                    mat_t_vec(q, &scaled)
                };
                Ok(LowRankFold {
                    d: (0..m).map(|i| eig.S()[i]).collect(),
                    p1: apply(fold.v_phi.as_ref()),
                    p2: apply(fold.v_mphi.as_ref()),
                    f_t: [
                        apply_vec(&fold.v_t[0]),
                        apply_vec(&fold.v_t[1]),
                        apply_vec(&fold.v_t[2]),
                        apply_vec(&fold.v_t[3]),
                    ],
                })
            })
            .collect()
    }

    /// The predictive mean and variance (normalised units) of each target
    /// point `j` when its fold is held out, at similarity `lambda`, for
    /// `folds` from [`Self::at_noise`] at `noise_t`: `each(j, m, v)`.
    pub(crate) fn held_out_predictions(
        &self,
        folds: &[LowRankFold],
        noise_t: f64,
        lambda: f64,
        mut each: impl FnMut(usize, f64, f64),
    ) {
        let l2 = lambda * lambda;
        let (k_diag, g_diag) = (self.form.k_diag(), self.form.g_diag());
        let mut quadratics = Vec::new();
        for (basis, fold) in self.folds.iter().zip(folds) {
            let scale: Vec<f64> = fold
                .d
                .iter()
                .map(|d| 1.0 / (1.0 - l2 * d).max(SCALE_FLOOR))
                .collect();
            // F S t, t = t_y - lam t_0, S = I - lam^2 M.
            let [a1, a0, b1, b0] = &fold.f_t;
            let fst: Vec<f64> = (0..scale.len())
                .map(|k| (a1[k] - lambda * a0[k] - l2 * (b1[k] - lambda * b0[k])) * scale[k])
                .collect();
            quadratics.clear();
            quadratics.resize(basis.held_out.len(), (0.0, 0.0));
            vectorized(QuadraticTerms {
                p1: &fold.p1,
                p2: &fold.p2,
                f: &fst,
                s: &scale,
                l2,
                out: &mut quadratics,
            });
            for (h, &j) in basis.held_out.iter().enumerate() {
                let [e1, e0, f1, f0] = basis.phi_t[h];
                let (quad_mean, quad_var) = quadratics[h];
                let phi_st = e1 - lambda * e0 - l2 * (f1 - lambda * f0);
                let m = lambda * self.mu0[j] + (phi_st - quad_mean) / noise_t;
                each(j, m, k_diag[j] - l2 * g_diag[j] + noise_t - quad_var);
            }
        }
    }
}

/// Column `h` of `x` as a slice (a faer column is contiguous).
fn column_slice(x: &Mat<f64>, h: usize) -> &[f64] {
    x.col(h)
        .try_as_col_major()
        .expect("an owned faer matrix stores each column contiguously")
        .as_slice()
}

/// For each held-out column h, with `c = p1_h - lam^2 p2_h`: `(sum_k c_k
/// f_k, sum_k c_k^2 s_k)`, in the widest vectors the CPU has (the loop
/// that every lambda of every fold runs over every held-out point).
struct QuadraticTerms<'a> {
    p1: &'a Mat<f64>,
    p2: &'a Mat<f64>,
    f: &'a [f64],
    s: &'a [f64],
    l2: f64,
    out: &'a mut [(f64, f64)],
}

impl Vectorizable for QuadraticTerms<'_> {
    type Output = ();

    #[inline(always)]
    fn run<M: MulAdd, S: pulp::Simd>(self, simd: S) -> Self::Output {
        let (f_head, f_tail) = S::as_simd_f64s(self.f);
        let (s_head, s_tail) = S::as_simd_f64s(self.s);
        let minus_l2 = simd.splat_f64s(-self.l2);
        let zero = simd.splat_f64s(0.0);
        for (h, out) in self.out.iter_mut().enumerate() {
            let (a_head, a_tail) = S::as_simd_f64s(column_slice(self.p1, h));
            let (b_head, b_tail) = S::as_simd_f64s(column_slice(self.p2, h));
            // Two accumulators of each kind: independent chains of
            // multiply-adds keep the pipeline full.
            let (mut mean, mut var) = ([zero; 2], [zero; 2]);
            for (k, (a, b)) in a_head.iter().zip(b_head).enumerate() {
                let c = simd.mul_add_e_f64s(minus_l2, *b, *a);
                mean[k % 2] = simd.mul_add_e_f64s(c, f_head[k], mean[k % 2]);
                var[k % 2] = simd.mul_add_e_f64s(simd.mul_f64s(c, c), s_head[k], var[k % 2]);
            }
            let mut m = simd.reduce_sum_f64s(simd.add_f64s(mean[0], mean[1]));
            let mut v = simd.reduce_sum_f64s(simd.add_f64s(var[0], var[1]));
            for (k, (a, b)) in a_tail.iter().zip(b_tail).enumerate() {
                let c = M::mul_add(-self.l2, *b, *a);
                m = M::mul_add(c, f_tail[k], m);
                v = M::mul_add(c * c, s_tail[k], v);
            }
            *out = (m, v);
        }
    }
}

/// One fold at one sigma_T (see [`TargetBasis::at_noise`]).
#[derive(Debug, Clone)]
pub(crate) struct LowRankFold {
    d: Vec<f64>,
    /// `F phi_h`, `F M phi_h` (m x n_H).
    p1: Mat<f64>,
    p2: Mat<f64>,
    /// `F t_y`, `F t_0`, `F M t_y`, `F M t_0`.
    f_t: [Vec<f64>; 4],
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::data::Dataset;
    use crate::base::rng::SeededRng;
    use crate::hyper::fit::fit_gpr;
    use crate::hyper::options::FitOptions;
    use crate::kernels::kernel::KernelKind;
    use crate::transfer::basis_form::TargetPoints;
    use crate::transfer::cv::ComponentCv;

    /// A sigmoid slip curve sampled on `[lo, hi)` with noise.
    fn curve(rng: &mut SeededRng, n: usize, lo: f64, hi: f64, mid: f64) -> Dataset {
        let rows: Vec<Vec<f64>> = (0..n).map(|_| vec![rng.uniform_in(lo, hi)]).collect();
        let y: Vec<f64> = rows
            .iter()
            .map(|r| 1.0 / (1.0 + (-(r[0] - mid) / 3.0).exp()) + 0.04 * rng.normal())
            .collect();
        Dataset::new(&rows, &y).expect("valid")
    }

    fn prior(kind: KernelKind, target: &Dataset, seed: u64) -> TransferPrior {
        let mut rng = SeededRng::new(seed);
        let source = curve(&mut rng, 150, 0.0, 28.0, 13.0);
        let (model, _) = fit_gpr(source, kind, &FitOptions::default()).expect("fits");
        TransferPrior::exact(Arc::new(model), target.x()).expect("prior")
    }

    fn largest_gap(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    /// With no more distinct target inputs than inducing inputs the basis
    /// spans the target's covariance: the densities are the exact ones (to
    /// the rounding of an ill-conditioned `K_UU`).
    #[test]
    fn a_basis_on_every_target_input_gives_the_exact_densities() {
        let mut rng = SeededRng::new(3);
        let target = curve(&mut rng, 40, 0.0, 6.0, 14.0);
        let prior = prior(KernelKind::SquaredExponential, &target, 5);
        let points = TargetPoints::of(target.x());
        assert_eq!(points.inducing().nrows(), 40);
        let basis = Arc::new(TargetBasis::new(&prior, &points, target.y(), 5).expect("basis"));
        for sigma in [0.02, 0.05, 0.2] {
            let exact = ComponentCv::new(&prior, target.y(), sigma, 5).expect("exact");
            let low = ComponentCv::over_basis(&prior, &basis, target.y(), sigma).expect("basis");
            for lambda in [-0.5, 0.0, 0.6, 0.9, 0.99] {
                let (a, b) = (exact.log_densities(lambda), low.log_densities(lambda));
                let gap = largest_gap(&a, &b);
                assert!(gap < 1e-5, "sigma {sigma} lambda {lambda}: {gap}");
            }
        }
    }

    /// Many samples of a smooth curve over 64 inducing inputs, under each
    /// kernel family: every point's CV log density within 1e-5 of the
    /// exact one, and the sums, which choose lambda and sigma_T, within
    /// 0.1%.
    #[test]
    fn many_samples_over_the_basis_match_the_exact_densities() {
        for (kind, seed) in [
            (KernelKind::SquaredExponential, 7),
            (KernelKind::LinearSe, 8),
            (KernelKind::Linear, 9),
        ] {
            let mut rng = SeededRng::new(seed);
            let target = curve(&mut rng, 400, -2.0, 8.0, 14.0);
            let prior = prior(kind, &target, seed + 10);
            let points = TargetPoints::of(target.x());
            assert_eq!(points.inducing().nrows(), TARGET_INDUCING);
            let basis = Arc::new(TargetBasis::new(&prior, &points, target.y(), 5).expect("basis"));
            for sigma in [0.03, 0.1] {
                let exact = ComponentCv::new(&prior, target.y(), sigma, 5).expect("exact");
                let low =
                    ComponentCv::over_basis(&prior, &basis, target.y(), sigma).expect("basis");
                for lambda in [0.0, 0.8, 0.97] {
                    let (a, b) = (exact.log_densities(lambda), low.log_densities(lambda));
                    let gap = largest_gap(&a, &b);
                    assert!(gap < 1e-5, "{kind:?} sigma {sigma} lambda {lambda}: {gap}");
                    let (sa, sb): (f64, f64) = (a.iter().sum(), b.iter().sum());
                    assert!(
                        (sa - sb).abs() <= 1e-3 * sa.abs(),
                        "{kind:?} sigma {sigma} lambda {lambda}: {sa} vs {sb}"
                    );
                }
            }
        }
    }
}

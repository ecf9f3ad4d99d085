//! Transfer GPR between one source and the target (method.md §3), computed by
//! the fast path of §8 through the source posterior: the source is
//! conditioned on once, so each (lambda, sigma_T) candidate costs one
//! n_T x n_T factorisation. The source enters only through its posterior
//! mean and `V_Z` (exact, or sparse as in §9), never its raw samples. A
//! target of more than [`EXACT_TARGET_LIMIT`] samples is held in a basis
//! of its inputs instead (§8.4), at O(n_T m^2) and no n_T x n_T matrix.

use std::sync::Arc;

use faer::{Mat, MatRef};

use crate::base::data::validate_queries;
use crate::base::error::{EngineError, Result, ensure_finite};
use crate::base::linalg::{Cholesky, a_b, at_b, column_sq_norms, mat_t_vec};
use crate::gp::exact::GpModel;
use crate::gp::joint::JointGaussian;
use crate::kernels::covariance::CovarianceFunction;
use crate::transfer::basis_form::{BasisForm, TARGET_INDUCING, TargetPoints};

/// Targets of more samples than this are conditioned over a basis of
/// their inputs (§8.4); up to it, where the basis would hold every target
/// input and save nothing, exactly.
pub const EXACT_TARGET_LIMIT: usize = TARGET_INDUCING;

/// Below this, `1 - lam^2 d` is taken as this: `d` may exceed 1 by
/// rounding where a source explains a basis direction entirely.
pub(crate) const SCALE_FLOOR: f64 = 1e-12;

/// Checks lambda is in [-1, 1] (method.md §3).
pub fn check_lambda(lambda: f64) -> Result<()> {
    if !(-1.0..=1.0).contains(&lambda) {
        return Err(EngineError::LambdaOutOfRange { value: lambda });
    }
    Ok(())
}

/// Checks a target noise standard deviation (physical units).
pub fn check_sigma_t(sigma_t: f64) -> Result<()> {
    if !(sigma_t.is_finite() && sigma_t > 0.0) {
        return Err(EngineError::InvalidParameter {
            name: "sigma_t",
            reason: format!("must be positive and finite, got {sigma_t}"),
        });
    }
    Ok(())
}

/// How the target's covariance is held: its n_T x n_T blocks (§8), or
/// a basis of its inputs (§8.4).
#[derive(Debug, Clone)]
enum TargetForm {
    Exact {
        v_t: Mat<f64>,
        g: Mat<f64>,
        k_tt: Mat<f64>,
    },
    Basis(Arc<BasisForm>),
}

/// Everything that depends on the source and the target *inputs* only:
/// `mu0 = K_TS alpha`, `V_T = L^-1 K_ST`, `G = V_T^T V_T`, `K_TT` (§8), or
/// their basis form (§8.4).
#[derive(Debug, Clone)]
pub struct TransferPrior {
    source: Arc<GpModel>,
    x_t: Mat<f64>,
    mu0: Vec<f64>,
    form: TargetForm,
}

impl TransferPrior {
    /// Conditions the target prior on `source`'s data, for target inputs
    /// `x_t`: exactly up to [`EXACT_TARGET_LIMIT`] inputs, over a basis
    /// beyond.
    pub fn new(source: Arc<GpModel>, x_t: MatRef<'_, f64>) -> Result<Self> {
        Self::with_points(source, x_t, &TargetPoints::of(x_t))
    }

    /// [`Self::new`] with the basis points of `x_t` made once for several
    /// sources.
    pub fn with_points(
        source: Arc<GpModel>,
        x_t: MatRef<'_, f64>,
        points: &TargetPoints,
    ) -> Result<Self> {
        if x_t.nrows() > EXACT_TARGET_LIMIT {
            Self::over_basis(source, x_t, points)
        } else {
            Self::exact(source, x_t)
        }
    }

    /// The prior with the target held exactly, at any size (§8).
    pub fn exact(source: Arc<GpModel>, x_t: MatRef<'_, f64>) -> Result<Self> {
        let (mu0, v_t) = Self::source_terms(&source, x_t)?;
        let form = TargetForm::Exact {
            g: at_b(v_t.as_ref(), v_t.as_ref()),
            k_tt: source.kernel().gram(x_t),
            v_t,
        };
        Ok(Self {
            source,
            x_t: x_t.to_owned(),
            mu0,
            form,
        })
    }

    /// The prior with the target held in a basis over `points` chosen
    /// among its inputs ([`TargetPoints::of`]), at any size (§8.4).
    pub fn over_basis(
        source: Arc<GpModel>,
        x_t: MatRef<'_, f64>,
        points: &TargetPoints,
    ) -> Result<Self> {
        let (mu0, v_t) = Self::source_terms(&source, x_t)?;
        let g_diag = column_sq_norms(v_t.as_ref());
        let form = TargetForm::Basis(Arc::new(BasisForm::new(&source, x_t, points, g_diag)?));
        Ok(Self {
            source,
            x_t: x_t.to_owned(),
            mu0,
            form,
        })
    }

    /// `mu0 = K_TS alpha` and `V_T` for target inputs `x_t`.
    fn source_terms(source: &GpModel, x_t: MatRef<'_, f64>) -> Result<(Vec<f64>, Mat<f64>)> {
        validate_queries(x_t, source.dim())?;
        let k_st = source.basis_features(x_t);
        let mu0 = mat_t_vec(k_st.as_ref(), source.mean_weights());
        Ok((mu0, source.project(k_st.as_ref())))
    }

    /// The basis the target is held in, if it is (§8.4).
    pub fn basis_form(&self) -> Option<&Arc<BasisForm>> {
        match &self.form {
            TargetForm::Basis(b) => Some(b),
            TargetForm::Exact { .. } => None,
        }
    }

    /// `G_jj` at each target input (exact in either form).
    pub fn g_diag(&self) -> Vec<f64> {
        match &self.form {
            TargetForm::Exact { g, .. } => (0..g.nrows()).map(|j| g[(j, j)]).collect(),
            TargetForm::Basis(b) => b.g_diag().to_vec(),
        }
    }

    /// The source model.
    pub fn source(&self) -> &Arc<GpModel> {
        &self.source
    }

    /// Target inputs.
    pub fn x_t(&self) -> MatRef<'_, f64> {
        self.x_t.as_ref()
    }

    /// `K_TS alpha`: the source posterior mean at the target inputs.
    pub fn mu0(&self) -> &[f64] {
        &self.mu0
    }

    /// `V_T^T V_T`, when the target is held exactly.
    pub fn g(&self) -> Option<MatRef<'_, f64>> {
        match &self.form {
            TargetForm::Exact { g, .. } => Some(g.as_ref()),
            TargetForm::Basis(_) => None,
        }
    }

    /// `K_TT` in the source kernel, when the target is held exactly.
    pub fn k_tt(&self) -> Option<MatRef<'_, f64>> {
        match &self.form {
            TargetForm::Exact { k_tt, .. } => Some(k_tt.as_ref()),
            TargetForm::Basis(_) => None,
        }
    }

    /// The target noise variance in this source's normalised units:
    /// sigma_T is physical and shared, so it is `(sigma_T / s_i)^2` here (§3).
    pub fn normalised_noise(&self, sigma_t: f64) -> f64 {
        (sigma_t / self.source.normalization().std).powi(2)
    }

    /// Where the target noise is at its fitted level: the box of the
    /// target inputs, per feature its lowest and highest value (§10.2).
    pub fn noise_box(&self) -> (Vec<f64>, Vec<f64>) {
        let d = self.x_t.ncols();
        let column = |j: usize| self.x_t.col(j).iter().copied();
        (
            (0..d)
                .map(|j| column(j).fold(f64::INFINITY, f64::min))
                .collect(),
            (0..d)
                .map(|j| column(j).fold(f64::NEG_INFINITY, f64::max))
                .collect(),
        )
    }

    /// The target noise variance at each row of `x` over its fitted level,
    /// 1 inside the target inputs' box, growing outside it as the source's
    /// noise does (§10.2).
    pub fn noise_factors(&self, x: MatRef<'_, f64>) -> Vec<f64> {
        let growth = self.source.noise_growth();
        if growth.is_none() {
            return vec![1.0; x.nrows()];
        }
        let (lo, hi) = self.noise_box();
        let mut row = vec![0.0; x.ncols()];
        (0..x.nrows())
            .map(|i| {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = x[(i, j)];
                }
                growth.factor(&row, &lo, &hi)
            })
            .collect()
    }

    /// `B = K_TT - lam^2 G + s2_T I` (§8), when the target is held exactly.
    pub fn b_matrix(&self, lambda: f64, noise_t: f64) -> Option<Mat<f64>> {
        Some(b_of(self.k_tt()?, self.g()?, lambda, noise_t))
    }

    /// Adds one streamed target input: one new column of V_T, O(n_S^2),
    /// instead of rebuilding the prior (§8). A target held in a basis, or
    /// one that outgrows [`EXACT_TARGET_LIMIT`], is built again.
    pub fn push_target(&mut self, x_new: &[f64]) -> Result<()> {
        let d = self.x_t.ncols();
        if x_new.len() != d {
            return Err(EngineError::DimensionMismatch {
                what: "target feature vector",
                expected: d,
                got: x_new.len(),
            });
        }
        ensure_finite("target input", x_new)?;
        let n = self.x_t.nrows();
        if self.basis_form().is_some() || n + 1 > EXACT_TARGET_LIMIT {
            let old_x = &self.x_t;
            let grown = Mat::from_fn(
                n + 1,
                d,
                |i, j| if i < n { old_x[(i, j)] } else { x_new[j] },
            );
            *self = Self::new(self.source.clone(), grown.as_ref())?;
            return Ok(());
        }
        let TargetForm::Exact { v_t, g, k_tt } = &mut self.form else {
            return Ok(());
        };
        let source = self.source.clone();
        let kernel = source.kernel();
        let q = Mat::from_fn(1, d, |_, j| x_new[j]);
        let k_sq = source.basis_features(q.as_ref());
        let v = source.project(k_sq.as_ref());
        let k_tq = kernel.cross(self.x_t.as_ref(), q.as_ref());
        let g_tq = at_b(v_t.as_ref(), v.as_ref());
        let k_qq = kernel.diag(q.as_ref())[0];
        let g_qq: f64 = v.col(0).iter().map(|x| x * x).sum();
        self.mu0
            .push(mat_t_vec(k_sq.as_ref(), source.mean_weights())[0]);
        let grow = |old: &Mat<f64>, cross: &Mat<f64>, corner: f64| {
            Mat::from_fn(n + 1, n + 1, |i, j| match (i < n, j < n) {
                (true, true) => old[(i, j)],
                (true, false) => cross[(i, 0)],
                (false, true) => cross[(j, 0)],
                (false, false) => corner,
            })
        };
        *g = grow(g, &g_tq, g_qq);
        *k_tt = grow(k_tt, &k_tq, k_qq);
        let (ns, old_v) = (v_t.nrows(), &*v_t);
        *v_t = Mat::from_fn(
            ns,
            n + 1,
            |i, j| if j < n { old_v[(i, j)] } else { v[(i, 0)] },
        );
        let old_x = &self.x_t;
        self.x_t = Mat::from_fn(
            n + 1,
            d,
            |i, j| if i < n { old_x[(i, j)] } else { x_new[j] },
        );
        Ok(())
    }

    /// The transfer GPR for similarity `lambda`, target noise `sigma_t`
    /// (physical) and target outputs `y_t` (physical).
    pub fn condition(&self, lambda: f64, sigma_t: f64, y_t: &[f64]) -> Result<TransferGpr> {
        check_lambda(lambda)?;
        check_sigma_t(sigma_t)?;
        ensure_finite("target outputs", y_t)?;
        if y_t.len() != self.x_t.nrows() {
            return Err(EngineError::DimensionMismatch {
                what: "target outputs",
                expected: self.x_t.nrows(),
                got: y_t.len(),
            });
        }
        let norm = self.source.normalization();
        let noise_t = self.normalised_noise(sigma_t);
        // r = y~_T - lam mu0
        let r: Vec<f64> = y_t
            .iter()
            .zip(&self.mu0)
            .map(|(&y, &m)| norm.forward(y) - lambda * m)
            .collect();
        let solution = match &self.form {
            TargetForm::Basis(form) => Solution::over_basis(form, lambda, noise_t, &r)?,
            TargetForm::Exact { k_tt, g, .. } => {
                let b = b_of(k_tt.as_ref(), g.as_ref(), lambda, noise_t);
                let chol_b = Cholesky::factor(b.as_ref())?;
                // beta = B^-1 (y~_T - lam mu0)
                let beta = chol_b.solve_vec(&r);
                Solution::Exact { chol_b, beta }
            }
        };
        Ok(TransferGpr {
            prior: self.clone(),
            lambda,
            sigma_t,
            noise_t,
            solution,
        })
    }
}

/// `B = K_TT - lam^2 G + s2_T I` (§8).
fn b_of(k_tt: MatRef<'_, f64>, g: MatRef<'_, f64>, lambda: f64, noise_t: f64) -> Mat<f64> {
    let l2 = lambda * lambda;
    Mat::from_fn(k_tt.nrows(), k_tt.nrows(), |i, j| {
        k_tt[(i, j)] - l2 * g[(i, j)] + if i == j { noise_t } else { 0.0 }
    })
}

/// A component conditioned on the target: `B`'s factor and `beta` (§8),
/// or its basis form (§8.4).
#[derive(Debug, Clone)]
pub(crate) enum Solution {
    Exact {
        chol_b: Cholesky,
        beta: Vec<f64>,
    },
    /// With `s = phi(x) - lam^2 N V_x` at a point x, the target's share of
    /// the mean is `s^T mu` and of the covariance `|T^(1/2) s|^2 + sum_k
    /// (W^T s)_k^2 c_k`, `c_k = lam^2 / (1 - lam^2 d_k)`.
    Basis {
        mu: Vec<f64>,
        t_half: Mat<f64>,
        w: Mat<f64>,
        scale: Vec<f64>,
        /// `h = (P + s2 I)^-1 t`, `t = Phi^T (y~_T - lam mu0)`.
        h: Vec<f64>,
        /// `c o Q^T N^T h`.
        eta_mid: Vec<f64>,
    },
}

impl Solution {
    /// §8.4: `mu = h + W (c o Q^T N^T h)`.
    fn over_basis(form: &BasisForm, lambda: f64, noise_t: f64, r: &[f64]) -> Result<Self> {
        let l2 = lambda * lambda;
        let phi = form.phi();
        let t: Vec<f64> = (0..phi.nrows())
            .map(|k| (0..phi.ncols()).map(|j| phi[(k, j)] * r[j]).sum())
            .collect();
        ensure_finite("basis weights", &t)?;
        let spectrum = form.model_spectrum(noise_t)?;
        let h = mat_t_vec(spectrum.p_shifted_inverse.as_ref(), &t);
        let scale: Vec<f64> = spectrum
            .d
            .iter()
            .map(|d| l2 / (1.0 - l2 * d).max(SCALE_FLOOR))
            .collect();
        let n_h = mat_t_vec(form.n(), &h);
        let qnh = mat_t_vec(spectrum.q.as_ref(), &n_h);
        let eta_mid: Vec<f64> = qnh.iter().zip(&scale).map(|(a, c)| a * c).collect();
        let w_eta = mat_t_vec(spectrum.w.transpose(), &eta_mid);
        let mu = h.iter().zip(&w_eta).map(|(a, b)| a + b).collect();
        Ok(Self::Basis {
            mu,
            t_half: spectrum.t_half,
            w: spectrum.w,
            scale,
            h,
            eta_mid,
        })
    }
}

/// A transfer GPR conditioned on source and target data (eqs. 10-11).
#[derive(Debug, Clone)]
pub struct TransferGpr {
    prior: TransferPrior,
    lambda: f64,
    sigma_t: f64,
    noise_t: f64,
    solution: Solution,
}

/// [`TransferGpr::terms`]: the normalised mean and `z = L_B^-1 c*` (the
/// target's share of the covariance), one column per point.
struct PointTerms {
    mean: Vec<f64>,
    z: Mat<f64>,
}

/// What every component of one source shares at a batch of points: the
/// source's features there and `V_*` (its share of the covariance), one
/// column per point.
struct SourceTerms {
    k_sq: Mat<f64>,
    v_q: Mat<f64>,
}

/// What the joint predictives (method.md §11.1) of every component of one
/// source share at a batch of points: its terms, the kernel between the
/// points and the source's reduction `V_a^T V_b`, so that components that
/// differ only in lambda (and the target's solution) make them once.
pub struct SourceJoint {
    source: Arc<GpModel>,
    terms: SourceTerms,
    kernel: Mat<f64>,
    reduction: Mat<f64>,
}

/// Predictions of one component at a batch of points, physical units.
#[derive(Debug, Clone, PartialEq)]
pub struct ComponentPrediction {
    /// Mean.
    pub mean: Vec<f64>,
    /// Variance of the latent function.
    pub latent_variance: Vec<f64>,
    /// Variance of an observation (latent + sigma_T^2).
    pub variance: Vec<f64>,
}

impl TransferGpr {
    /// Similarity lambda.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// Target noise sd, physical units.
    pub fn sigma_t(&self) -> f64 {
        self.sigma_t
    }

    /// The source/target prior it was built from.
    pub fn prior(&self) -> &TransferPrior {
        &self.prior
    }

    /// Jitter the B factorisation (or the basis prior's) needed.
    pub fn jitter(&self) -> f64 {
        match (&self.solution, self.prior.basis_form()) {
            (Solution::Exact { chol_b, .. }, _) => chol_b.jitter(),
            (Solution::Basis { .. }, Some(form)) => form.jitter(),
            (Solution::Basis { .. }, None) => 0.0,
        }
    }

    /// The target noise variance in the source's normalised units.
    pub(crate) fn normalised_noise(&self) -> f64 {
        self.noise_t
    }

    /// How the component is conditioned (§8 or §8.4).
    pub(crate) fn solution(&self) -> &Solution {
        &self.solution
    }

    /// Latent mean and variance in the source's normalised units (§8):
    /// `m = lam K_*S alpha + c*^T B^-1 (y_T - lam mu0)`,
    /// `v = k** - lam^2 V_*^T V_* - c*^T B^-1 c*`, `c* = K_T* - lam^2 V_T^T V_*`.
    pub fn predict_normalised(&self, x: MatRef<'_, f64>) -> Result<(Vec<f64>, Vec<f64>)> {
        let shared = self.source_terms(x)?;
        let terms = self.terms(x, &shared)?;
        let source_reduction = column_sq_norms(shared.v_q.as_ref());
        let target_reduction = column_sq_norms(terms.z.as_ref());
        let var = self
            .prior
            .source
            .kernel()
            .diag(x)
            .iter()
            .zip(source_reduction.iter().zip(&target_reduction))
            .map(|(k, (s, t))| (k - self.lambda * self.lambda * s - t).max(0.0))
            .collect();
        Ok((terms.mean, var))
    }

    /// The latent mean and covariance at all rows of `x` jointly
    /// (method.md §11.1), physical units: the variance of
    /// [`Self::predict_normalised`] with `k**` and the two reductions
    /// taken between points, `k(a, b) - lam^2 V_a^T V_b - z_a^T z_b`,
    /// `z = L_B^-1 c*`.
    pub fn predict_joint(&self, x: MatRef<'_, f64>) -> Result<JointGaussian> {
        self.predict_joint_sharing(x, &self.source_joint(x)?)
    }

    /// What [`Self::predict_joint`] of every component of this one's
    /// source shares at `x`.
    pub fn source_joint(&self, x: MatRef<'_, f64>) -> Result<SourceJoint> {
        let terms = self.source_terms(x)?;
        Ok(SourceJoint {
            source: self.prior.source.clone(),
            reduction: at_b(terms.v_q.as_ref(), terms.v_q.as_ref()),
            kernel: self.prior.source.kernel().cross(x, x),
            terms,
        })
    }

    /// Whether `shared` was made for this component's source.
    pub fn shares_source(&self, shared: &SourceJoint) -> bool {
        Arc::ptr_eq(&self.prior.source, &shared.source)
    }

    /// [`Self::predict_joint`] from what its source's components share
    /// (made by [`Self::source_joint`] at the same `x`, for this source).
    pub fn predict_joint_sharing(
        &self,
        x: MatRef<'_, f64>,
        shared: &SourceJoint,
    ) -> Result<JointGaussian> {
        if !self.shares_source(shared) {
            return Err(EngineError::InvalidParameter {
                name: "source joint",
                reason: "made for another source".into(),
            });
        }
        let terms = self.terms(x, &shared.terms)?;
        let l2 = self.lambda * self.lambda;
        let target = at_b(terms.z.as_ref(), terms.z.as_ref());
        let norm = self.prior.source.normalization();
        let mut cov = shared.kernel.clone();
        for j in 0..cov.ncols() {
            for i in 0..cov.nrows() {
                cov[(i, j)] = norm
                    .back_variance(cov[(i, j)] - l2 * shared.reduction[(i, j)] - target[(i, j)]);
            }
        }
        Ok(JointGaussian::new(
            terms.mean.iter().map(|&m| norm.back(m)).collect(),
            cov,
            vec![norm.back_variance(self.noise_t); x.nrows()],
        ))
    }

    /// The observation noise variance at each row of `x` (physical) if the
    /// target's grows as the source's does (§10.2): sigma_T^2 inside the
    /// target inputs' box, growing outside it.
    pub fn grown_noise_variance(&self, x: MatRef<'_, f64>) -> Vec<f64> {
        let norm = self.prior.source.normalization();
        self.prior
            .noise_factors(x)
            .into_iter()
            .map(|f| norm.back_variance(self.noise_t * f))
            .collect()
    }

    /// The source's part of the terms at `x`, the same for every
    /// component of the source.
    fn source_terms(&self, x: MatRef<'_, f64>) -> Result<SourceTerms> {
        let source = &self.prior.source;
        validate_queries(x, source.dim())?;
        let k_sq = source.basis_features(x);
        let v_q = source.project(k_sq.as_ref());
        Ok(SourceTerms { k_sq, v_q })
    }

    /// What the mean and the (co)variances at `x` are made of (§8), from
    /// the source's part.
    fn terms(&self, x: MatRef<'_, f64>, shared: &SourceTerms) -> Result<PointTerms> {
        let source = &self.prior.source;
        let kernel = source.kernel();
        let lam = self.lambda;
        let l2 = lam * lam;
        let (k_sq, v_q) = (&shared.k_sq, &shared.v_q);
        let source_mean = mat_t_vec(k_sq.as_ref(), source.mean_weights());
        let (chol_b, beta, v_t) = match (&self.solution, &self.prior.form) {
            (Solution::Exact { chol_b, beta }, TargetForm::Exact { v_t, .. }) => {
                (chol_b, beta, v_t)
            }
            (
                Solution::Basis {
                    mu,
                    t_half,
                    w,
                    scale,
                    ..
                },
                TargetForm::Basis(form),
            ) => {
                // s = phi - lam^2 N V_x; m = lam mu_S + s^T mu; the target's
                // share of the covariance is z^T z, z = [T^(1/2) s; c^(1/2)
                // o W^T s] (§8.4).
                let phi_q = form.features(source, x);
                let v_fac = a_b(source.query_factor()?.as_ref(), k_sq.as_ref());
                let n_v = a_b(form.n(), v_fac.as_ref());
                let s = Mat::from_fn(phi_q.nrows(), phi_q.ncols(), |i, j| {
                    phi_q[(i, j)] - l2 * n_v[(i, j)]
                });
                let target_mean = mat_t_vec(s.as_ref(), mu);
                let mean = source_mean
                    .iter()
                    .zip(&target_mean)
                    .map(|(a, b)| lam * a + b)
                    .collect();
                let upper = a_b(t_half.as_ref(), s.as_ref());
                let lower = at_b(w.as_ref(), s.as_ref());
                let m = upper.nrows();
                let z = Mat::from_fn(m + lower.nrows(), s.ncols(), |i, j| {
                    if i < m {
                        upper[(i, j)]
                    } else {
                        scale[i - m].sqrt() * lower[(i - m, j)]
                    }
                });
                return Ok(PointTerms { mean, z });
            }
            // `condition` solves in its prior's form.
            _ => {
                return Err(EngineError::InvalidParameter {
                    name: "transfer component",
                    reason: "conditioned in another form than its prior's".into(),
                });
            }
        };
        let mut c = kernel.cross(self.prior.x_t.as_ref(), x);
        let vtv = at_b(v_t.as_ref(), v_q.as_ref());
        for j in 0..c.ncols() {
            for i in 0..c.nrows() {
                c[(i, j)] -= l2 * vtv[(i, j)];
            }
        }
        let transfer_mean = mat_t_vec(c.as_ref(), beta);
        let mean = source_mean
            .iter()
            .zip(&transfer_mean)
            .map(|(s, t)| lam * s + t)
            .collect();
        let z = chol_b.lower_solve(c.as_ref());
        Ok(PointTerms { mean, z })
    }

    /// Predictive distribution in physical units.
    pub fn predict(&self, x: MatRef<'_, f64>) -> Result<ComponentPrediction> {
        let (mean, var) = self.predict_normalised(x)?;
        let norm = self.prior.source.normalization();
        Ok(ComponentPrediction {
            mean: mean.iter().map(|&m| norm.back(m)).collect(),
            latent_variance: var.iter().map(|&v| norm.back_variance(v)).collect(),
            variance: var
                .iter()
                .map(|&v| norm.back_variance(v + self.noise_t))
                .collect(),
        })
    }
}

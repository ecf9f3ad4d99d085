//! k-fold cross-validated predictive densities of one transfer component
//! (method.md §5), as a function of lambda.
//!
//! For a fold with training points R and held-out points H,
//! `B_R(lam) = C_R - lam^2 G_RR` with `C_R = K_RR + s2_T I`, in the
//! spectral form of [`LambdaFamily`]: one factorisation and one
//! eigendecomposition per (source, sigma_T, fold) make every lambda
//! candidate O(n_R n_H), exactly (not an approximation).

use std::sync::Arc;

use faer::Mat;

use crate::base::error::{EngineError, Result};
use crate::base::normal;
use crate::transfer::folds::{effective_folds, split};
use crate::transfer::lambda_family::LambdaFamily;
use crate::transfer::low_rank_cv::{LowRankFold, TargetBasis};
use crate::transfer::prior::TransferPrior;

/// One fold's precomputed system for one source and one sigma_T.
#[derive(Debug, Clone)]
struct FoldSystem {
    held_out: Vec<usize>,
    d: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    p1: Mat<f64>,
    p2: Mat<f64>,
    mu0_h: Vec<f64>,
    prior_var_h: Vec<f64>,
    g_hh: Vec<f64>,
}

/// The folds of a [`ComponentCv`]: exact (§8) or over a target basis
/// (§8.3).
#[derive(Debug, Clone)]
enum Folds {
    Exact(Vec<FoldSystem>),
    Basis(Arc<TargetBasis>, Vec<LowRankFold>),
}

/// Cross-validated densities of one component for any lambda, at a fixed
/// sigma_T.
#[derive(Debug, Clone)]
pub struct ComponentCv {
    folds: Folds,
    y_t: Vec<f64>,
    mean: f64,
    std: f64,
    noise_t: f64,
}

impl ComponentCv {
    /// Precomputes every fold for `prior` (source + target inputs), target
    /// outputs `y_t` (physical) and target noise `sigma_t` (physical).
    pub fn new(prior: &TransferPrior, y_t: &[f64], sigma_t: f64, k: usize) -> Result<Self> {
        let n = y_t.len();
        let k = effective_folds(n, k)?;
        let norm = prior.source().normalization();
        let noise_t = prior.normalised_noise(sigma_t);
        let y: Vec<f64> = y_t.iter().map(|&v| norm.forward(v)).collect();
        let (Some(k_tt), Some(g)) = (prior.k_tt(), prior.g()) else {
            return Err(EngineError::InvalidParameter {
                name: "target",
                reason: "held in a basis: cross-validate it over the basis".into(),
            });
        };
        let mu0 = prior.mu0();
        let mut folds = Vec::with_capacity(k);
        for f in 0..k {
            crate::base::cancel::check()?;
            let (train, held_out) = split(n, k, f);
            let nr = train.len();
            let c_r = Mat::from_fn(nr, nr, |a, b| {
                k_tt[(train[a], train[b])] + if a == b { noise_t } else { 0.0 }
            });
            let g_rr = Mat::from_fn(nr, nr, |a, b| g[(train[a], train[b])]);
            let family = LambdaFamily::new(c_r.as_ref(), g_rr.as_ref())?;
            let w_apply = |rhs: Mat<f64>| family.whiten(rhs.as_ref());
            let col = |v: Vec<f64>| Mat::from_fn(v.len(), 1, |i, _| v[i]);
            let a = w_apply(col(train.iter().map(|&j| y[j]).collect()));
            let b = w_apply(col(train.iter().map(|&j| mu0[j]).collect()));
            let k_rh = Mat::from_fn(nr, held_out.len(), |r, h| k_tt[(train[r], held_out[h])]);
            let g_rh = Mat::from_fn(nr, held_out.len(), |r, h| g[(train[r], held_out[h])]);
            folds.push(FoldSystem {
                d: family.d().to_vec(),
                a: a.col(0).iter().copied().collect(),
                b: b.col(0).iter().copied().collect(),
                p1: w_apply(k_rh),
                p2: w_apply(g_rh),
                mu0_h: held_out.iter().map(|&j| mu0[j]).collect(),
                prior_var_h: held_out.iter().map(|&j| k_tt[(j, j)]).collect(),
                g_hh: held_out.iter().map(|&j| g[(j, j)]).collect(),
                held_out,
            });
        }
        Ok(Self {
            folds: Folds::Exact(folds),
            y_t: y_t.to_vec(),
            mean: norm.mean,
            std: norm.std,
            noise_t,
        })
    }

    /// The same densities over `basis` (§8.3), for `prior`'s source at
    /// target noise `sigma_t` (physical): O(m^3) per fold here, O(n_H m)
    /// per fold and lambda after.
    pub fn over_basis(
        prior: &TransferPrior,
        basis: &Arc<TargetBasis>,
        y_t: &[f64],
        sigma_t: f64,
    ) -> Result<Self> {
        let norm = prior.source().normalization();
        let noise_t = prior.normalised_noise(sigma_t);
        Ok(Self {
            folds: Folds::Basis(Arc::clone(basis), basis.at_noise(noise_t)?),
            y_t: y_t.to_vec(),
            mean: norm.mean,
            std: norm.std,
            noise_t,
        })
    }

    /// Log predictive density of each target point (physical units) when its
    /// fold is held out, at similarity `lambda`.
    pub fn log_densities(&self, lambda: f64) -> Vec<f64> {
        let mut out = vec![0.0; self.y_t.len()];
        let mut density = |j: usize, m: f64, v: f64| {
            let v = v.max(self.noise_t * 1e-6);
            out[j] = normal::log_density(
                self.y_t[j],
                self.mean + self.std * m,
                self.std * self.std * v,
            );
        };
        let folds = match &self.folds {
            Folds::Exact(folds) => folds,
            Folds::Basis(basis, folds) => {
                basis.held_out_predictions(folds, self.noise_t, lambda, density);
                return out;
            }
        };
        let l2 = lambda * lambda;
        for fold in folds {
            let scale: Vec<f64> = fold.d.iter().map(|d| 1.0 / (1.0 - l2 * d)).collect();
            let r: Vec<f64> = fold
                .a
                .iter()
                .zip(&fold.b)
                .map(|(a, b)| a - lambda * b)
                .collect();
            for (h, &j) in fold.held_out.iter().enumerate() {
                let mut m = lambda * fold.mu0_h[h];
                let mut v = fold.prior_var_h[h] - l2 * fold.g_hh[h] + self.noise_t;
                for k in 0..scale.len() {
                    let c = fold.p1[(k, h)] - l2 * fold.p2[(k, h)];
                    m += c * scale[k] * r[k];
                    v -= c * c * scale[k];
                }
                density(j, m, v);
            }
        }
        out
    }
}

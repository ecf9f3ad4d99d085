//! The transfer GPR computed literally from the block covariance of eqs. 7-11.
//! O((n_S + n_T)^3) per candidate: kept only so tests and benchmarks can hold
//! the fast path of §8 against it.

use faer::{Mat, MatRef};

use crate::base::data::Dataset;
use crate::base::error::{EngineError, Result};
use crate::base::linalg::{Cholesky, column_sq_norms, mat_t_vec};
use crate::base::normal;
use crate::gp::exact::GpModel;
use crate::kernels::covariance::CovarianceFunction;
use crate::transfer::folds::{effective_folds, split};
use crate::transfer::prior::{TransferPrior, check_lambda, check_sigma_t};

/// The joint covariance
/// `C = [[K_SS + s2_S I, lam K_ST], [lam K_TS, K_TT + s2_T I]]` (eq. 7), in
/// the source's normalised units.
pub fn block_covariance(
    source: &GpModel,
    x_t: MatRef<'_, f64>,
    lambda: f64,
    noise_t: f64,
) -> Result<Mat<f64>> {
    let x_s = exact_data(source)?.x();
    let kernel = source.kernel();
    let n_s = x_s.nrows();
    let n_t = x_t.nrows();
    let k_ss = kernel.gram(x_s);
    let k_st = kernel.cross(x_s, x_t);
    let k_tt = kernel.gram(x_t);
    Ok(Mat::from_fn(n_s + n_t, n_s + n_t, |i, j| {
        match (i < n_s, j < n_s) {
            (true, true) => k_ss[(i, j)] + if i == j { source.noise_variance() } else { 0.0 },
            (true, false) => lambda * k_st[(i, j - n_s)],
            (false, true) => lambda * k_st[(j, i - n_s)],
            (false, false) => k_tt[(i - n_s, j - n_s)] + if i == j { noise_t } else { 0.0 },
        }
    }))
}

/// The training set of an exact source: the direct formulas need every
/// source sample, which a sparse source does not keep.
pub fn exact_data(source: &GpModel) -> Result<&Dataset> {
    source.data().ok_or_else(|| EngineError::InvalidParameter {
        name: "source",
        reason: "the direct block-matrix formulas need an exact (not sparse) source".into(),
    })
}

/// Latent mean and variance at `x` in normalised units by eqs. 10-11 on the
/// full block matrix; `y_t` and `sigma_t` are physical.
pub fn predict_direct(
    source: &GpModel,
    x_t: MatRef<'_, f64>,
    y_t: &[f64],
    lambda: f64,
    sigma_t: f64,
    x: MatRef<'_, f64>,
) -> Result<(Vec<f64>, Vec<f64>)> {
    check_lambda(lambda)?;
    check_sigma_t(sigma_t)?;
    let norm = source.normalization();
    let noise_t = (sigma_t / norm.std).powi(2);
    let c = block_covariance(source, x_t, lambda, noise_t)?;
    let chol = Cholesky::factor(c.as_ref())?;
    let data = exact_data(source)?;
    let mut y: Vec<f64> = data.y().iter().map(|&v| norm.forward(v)).collect();
    y.extend(y_t.iter().map(|&v| norm.forward(v)));
    let weights = chol.solve_vec(&y);
    let kernel = source.kernel();
    let n_s = data.len();
    let k_sq = kernel.cross(data.x(), x);
    let k_tq = kernel.cross(x_t, x);
    // Transfer cross-covariance k*^T = [lam K(x*, X_S), K(x*, X_T)] (eq. 10).
    let k_star = Mat::from_fn(n_s + x_t.nrows(), x.nrows(), |i, j| {
        if i < n_s {
            lambda * k_sq[(i, j)]
        } else {
            k_tq[(i - n_s, j)]
        }
    });
    let mean = mat_t_vec(k_star.as_ref(), &weights);
    let v = chol.lower_solve(k_star.as_ref());
    let var = kernel
        .diag(x)
        .iter()
        .zip(column_sq_norms(v.as_ref()))
        .map(|(k, r)| (k - r).max(0.0))
        .collect();
    Ok((mean, var))
}

/// The same densities computed from the block matrix of eqs. 7-11 for every
/// fold: O((n_S + n_R)^3) per call. For tests and benchmarks only
/// (§8's fast path is checked against it).
pub fn log_densities_direct(
    prior: &TransferPrior,
    y_t: &[f64],
    sigma_t: f64,
    k: usize,
    lambda: f64,
) -> Result<Vec<f64>> {
    let n = y_t.len();
    let k = effective_folds(n, k)?;
    let source = prior.source();
    let norm = source.normalization();
    let noise_t = prior.normalised_noise(sigma_t);
    let x_t = prior.x_t();
    let d = x_t.ncols();
    let mut out = vec![0.0; n];
    for f in 0..k {
        let (train, held_out) = split(n, k, f);
        let x_r = Mat::from_fn(train.len(), d, |a, c| x_t[(train[a], c)]);
        let y_r: Vec<f64> = train.iter().map(|&j| y_t[j]).collect();
        let x_h = Mat::from_fn(held_out.len(), d, |a, c| x_t[(held_out[a], c)]);
        let (m, v) = predict_direct(source, x_r.as_ref(), &y_r, lambda, sigma_t, x_h.as_ref())?;
        for (h, &j) in held_out.iter().enumerate() {
            out[j] =
                normal::log_density(y_t[j], norm.back(m[h]), norm.back_variance(v[h] + noise_t));
        }
    }
    Ok(out)
}

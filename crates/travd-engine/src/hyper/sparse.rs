//! Fitting a sparse source (method.md §9.3): hyperparameters by maximising
//! the VFE bound with its analytic gradient, inducing inputs chosen once by
//! seeded k-means++ and held fixed. Every pass over the data goes block by
//! block, so memory stays O(m x block) whatever n is.

use faer::{Mat, MatRef};

use crate::base::data::{Dataset, Normalization};
use crate::base::error::{EngineError, Result};
use crate::base::linalg::{a_b, at_b, column, mat_t_vec};
use crate::base::optimize::{Bounds, MinimizerState, Tolerances};
use crate::base::parallel::parallel_map;
use crate::base::rng::SeededRng;
use crate::base::support::InputBox;
use crate::gp::exact::GpModel;
use crate::gp::sparse::{
    Basis, INDUCING_JITTER, SparsePosterior, SparseSummary, blocks, with_jitter,
};
use crate::hyper::options::{
    DEPARTURE_INDUCING, FitOptions, FitReport, log_bounds, starting_points,
};
use crate::kernels::covariance::CovarianceFunction;
use crate::kernels::kernel::{Kernel, KernelKind};

/// The bound's gradient through the prior P (method.md §9.3): <J, dP>
/// with J = (T^T E T + p p^T) / 2. Only inducing inputs' blocks of P
/// depend on the hyperparameters (the line's weights have prior I), so for
/// [`Basis::LineAndInducing`] the contraction is over the departure's
/// block, with zeros for the line's (a3, a4).
fn prior_gradient(
    kernel: &Kernel,
    basis: &Basis,
    post: &SparsePosterior,
    p: MatRef<'_, f64>,
    jitter: f64,
) -> Vec<f64> {
    let (u, part, skipped) = match (basis, kernel) {
        (Basis::Inducing(u), _) => (u, kernel.clone(), 0),
        (Basis::LineAndInducing(u), Kernel::LinearSe(k)) => {
            (u, Kernel::SquaredExponential(k.se()), 2)
        }
        _ => return vec![0.0; kernel.log_params().len()],
    };
    let m = post.weights().len();
    let offset = m - u.nrows();
    let t = post.projection();
    let e = post.eigenvalues();
    let te = Mat::from_fn(m, m, |i, j| t[(i, j)] * e[i]);
    let tet = at_b(t, te.as_ref());
    let mu = u.nrows();
    let j_mat = Mat::from_fn(mu, mu, |a, b| {
        let (a, b) = (a + offset, b + offset);
        0.5 * (tet[(a, b)] + p[(a, 0)] * p[(b, 0)])
    });
    let kuu = with_jitter(part.gram(u.as_ref()), jitter);
    let mut g = vec![0.0; skipped];
    g.extend(part.contract_gradient(u.as_ref(), u.as_ref(), kuu.as_ref(), j_mat.as_ref()));
    g
}

/// The VFE bound of normalised outputs `y` and its gradient with respect to
/// the log hyperparameters `[kernel params..., log s2]` (§9.3).
///
/// With `alpha = C^-1 y = (y - K_fu w) / s2`, `p = K_UU^-1 K_uf alpha`,
/// `S = K_UU^-1 - Sigma = T^T T`:
/// `dF = 2 <H, dK_uf> - <J, dK_UU> - d tr(K_ff) / (2 s2)` with
/// `H = p alpha^T / 2 + S K_uf / (2 s2)`, `J = p p^T / 2 + T^T diag(e) T / 2`.
pub fn vfe_with_gradient(
    kind: KernelKind,
    basis: &Basis,
    x: MatRef<'_, f64>,
    y: &[f64],
    log_params: &[f64],
    threads: usize,
) -> Result<(f64, Vec<f64>)> {
    let d = x.ncols();
    let np = kind.n_params(d);
    let kernel = Kernel::from_log_params(kind, d, &log_params[..np]);
    let s2 = log_params[np].exp();
    let jitter = jitter_for(basis, &kernel);
    let summary = SparseSummary::of(&kernel, basis, x, y, threads)?;
    let n = summary.n as f64;
    let trace_kff = summary.trace_kff;
    let post = SparsePosterior::new(&kernel, s2, basis.clone(), jitter, summary)?;
    let m = post.weights().len();
    let w = post.weights();
    let residual = |xb: MatRef<'_, f64>, f: &Mat<f64>, yb: &[f64]| -> Vec<f64> {
        let fitted = at_b(f.as_ref(), column(w).as_ref());
        (0..xb.nrows())
            .map(|i| (yb[i] - fitted[(i, 0)]) / s2)
            .collect()
    };
    // Pass 2: K_uf alpha and alpha^T alpha.
    let parts = parallel_map(blocks(x.nrows()), threads, |(start, len)| {
        let xb = x.subrows(start, len);
        let f = basis.features(&kernel, xb);
        let alpha = residual(xb, &f, &y[start..start + len]);
        let kuf_alpha = mat_t_vec(f.transpose(), &alpha);
        (kuf_alpha, alpha.iter().map(|a| a * a).sum::<f64>())
    });
    let mut kuf_alpha = vec![0.0; m];
    let mut alpha_sq = 0.0;
    for (v, a) in parts {
        kuf_alpha.iter_mut().zip(v).for_each(|(acc, x)| *acc += x);
        alpha_sq += a;
    }
    let mut p = column(&kuf_alpha);
    post.prior_factor().solve_in_place(p.as_mut());
    let t = post.projection();
    let s_mat = at_b(t, t);
    // Pass 3: <H, dK_uf> per parameter.
    let parts = parallel_map(blocks(x.nrows()), threads, |(start, len)| {
        let xb = x.subrows(start, len);
        let f = basis.features(&kernel, xb);
        let alpha = residual(xb, &f, &y[start..start + len]);
        let mut h = a_b(s_mat.as_ref(), f.as_ref());
        for i in 0..len {
            for r in 0..m {
                h[(r, i)] = 0.5 * p[(r, 0)] * alpha[i] + h[(r, i)] / (2.0 * s2);
            }
        }
        contract_features(&kernel, basis, xb, f.as_ref(), h.as_ref())
    });
    let mut grad = vec![0.0; np + 1];
    for g in parts {
        for (acc, v) in grad.iter_mut().zip(g) {
            *acc += 2.0 * v;
        }
    }
    let g_prior = prior_gradient(&kernel, basis, &post, p.as_ref(), jitter);
    for (acc, v) in grad.iter_mut().zip(g_prior) {
        *acc -= v;
    }
    for (acc, v) in grad.iter_mut().zip(trace_gradient(&kernel, n, trace_kff)) {
        *acc -= v / (2.0 * s2);
    }
    // Noise: dF/ds2 = alpha^T alpha / 2 - tr(C^-1) / 2 + tr(K_ff - Q) / (2 s2^2).
    let e = post.eigenvalues();
    let tr_sigma_phi = s2 * e.iter().map(|v| v / (1.0 + v)).sum::<f64>();
    let tr_q = s2 * e.iter().sum::<f64>();
    let tr_c_inv = n / s2 - tr_sigma_phi / (s2 * s2);
    let d_s2 = 0.5 * alpha_sq - 0.5 * tr_c_inv + (trace_kff - tr_q) / (2.0 * s2 * s2);
    grad[np] = s2 * d_s2;
    let f = post.bound();
    if !f.is_finite() || grad.iter().any(|g| !g.is_finite()) {
        return Err(EngineError::Optimisation {
            reason: "non-finite sparse bound".into(),
        });
    }
    Ok((f, grad))
}

/// The jitter a basis gets under `kernel` (absolute).
pub fn jitter_for(basis: &Basis, kernel: &Kernel) -> f64 {
    match (basis, kernel) {
        (Basis::Inducing(_), Kernel::SquaredExponential(k)) => INDUCING_JITTER * k.a1,
        // The jitter is the departure's block's: it scales with a1, so its
        // gradient stays exact (P proportional to a1 there).
        (Basis::LineAndInducing(_), Kernel::LinearSe(k)) => INDUCING_JITTER * k.a1,
        (Basis::Inducing(u), k) => {
            let diag = k.diag(u.as_ref());
            INDUCING_JITTER * diag.iter().sum::<f64>() / diag.len().max(1) as f64
        }
        (Basis::LinearWeights | Basis::LineAndInducing(_), _) => 0.0,
    }
}

/// `sum_ri h_ri d psi_r(x_i) / d theta` for each log kernel parameter.
fn contract_features(
    kernel: &Kernel,
    basis: &Basis,
    x: MatRef<'_, f64>,
    f: MatRef<'_, f64>,
    h: MatRef<'_, f64>,
) -> Vec<f64> {
    match (basis, kernel) {
        (Basis::Inducing(u), _) => kernel.contract_gradient(u.as_ref(), x, f, h),
        (Basis::LinearWeights, _) => line_contraction(f, h).to_vec(),
        // The line's rows, then the departure's against the inducing inputs.
        (Basis::LineAndInducing(u), Kernel::LinearSe(k)) => {
            let d1 = x.ncols() + 1;
            let rows = f.nrows() - d1;
            let mut g = line_contraction(f.subrows(0, d1), h.subrows(0, d1)).to_vec();
            let se = Kernel::SquaredExponential(k.se());
            g.extend(se.contract_gradient(u.as_ref(), x, f.subrows(d1, rows), h.subrows(d1, rows)));
            g
        }
        (Basis::LineAndInducing(_), _) => vec![0.0; kernel.log_params().len()],
    }
}

/// The line's weight-space rows: psi_0 = sqrt(a3), psi_r = sqrt(a4) x_r,
/// each scaling with half its parameter's log.
fn line_contraction(f: MatRef<'_, f64>, h: MatRef<'_, f64>) -> [f64; 2] {
    let mut g = [0.0; 2];
    for i in 0..f.ncols() {
        g[0] += 0.5 * h[(0, i)] * f[(0, i)];
        for r in 1..f.nrows() {
            g[1] += 0.5 * h[(r, i)] * f[(r, i)];
        }
    }
    g
}

/// d tr(K_ff) / d log theta for each kernel parameter.
fn trace_gradient(kernel: &Kernel, n: f64, trace_kff: f64) -> Vec<f64> {
    match kernel {
        Kernel::SquaredExponential(k) => {
            let mut g = vec![0.0; 1 + k.a2.len()];
            g[0] = trace_kff;
            g
        }
        Kernel::Linear(k) => vec![n * k.a3, trace_kff - n * k.a3],
        // tr K_ff = n a3 + a4 sum |x|^2 + n a1
        Kernel::LinearSe(k) => {
            let mut g = vec![0.0; 3 + k.a2.len()];
            g[0] = n * k.a3;
            g[1] = trace_kff - n * k.a3 - n * k.a1;
            g[2] = n * k.a1;
            g
        }
    }
}

/// `m` inducing inputs for `x` by seeded k-means++ and ten Lloyd
/// iterations, in features scaled to unit variance; every distinct input
/// when there are no more than `m`.
pub fn choose_inducing(x: MatRef<'_, f64>, m: usize, seed: u64) -> Mat<f64> {
    let (n, d) = (x.nrows(), x.ncols());
    let distinct = distinct_rows(x);
    if distinct.len() <= m {
        return Mat::from_fn(distinct.len(), d, |i, j| x[(distinct[i], j)]);
    }
    let scale: Vec<f64> = (0..d)
        .map(|j| {
            let mean = x.col(j).iter().sum::<f64>() / n as f64;
            let var = x.col(j).iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
            if var > 0.0 { 1.0 / var.sqrt() } else { 1.0 }
        })
        .collect();
    let z = Mat::from_fn(n, d, |i, j| x[(i, j)] * scale[j]);
    let dist = |i: usize, c: &[f64]| -> f64 { (0..d).map(|j| (z[(i, j)] - c[j]).powi(2)).sum() };
    let mut rng = SeededRng::new(seed);
    let first = distinct[(rng.uniform() * distinct.len() as f64) as usize % distinct.len()];
    let mut centers: Vec<Vec<f64>> = vec![(0..d).map(|j| z[(first, j)]).collect()];
    let mut nearest: Vec<f64> = (0..n).map(|i| dist(i, &centers[0])).collect();
    while centers.len() < m {
        let total: f64 = nearest.iter().sum();
        if total <= 0.0 {
            break;
        }
        let mut target = rng.uniform() * total;
        let mut pick = n - 1;
        for (i, v) in nearest.iter().enumerate() {
            if target < *v {
                pick = i;
                break;
            }
            target -= v;
        }
        let c: Vec<f64> = (0..d).map(|j| z[(pick, j)]).collect();
        for (i, v) in nearest.iter_mut().enumerate() {
            *v = v.min(dist(i, &c));
        }
        centers.push(c);
    }
    for _ in 0..10 {
        let mut sums = vec![vec![0.0; d]; centers.len()];
        let mut counts = vec![0usize; centers.len()];
        for i in 0..n {
            // Each distance once; the first of equal nearest centres wins.
            let mut best = (0, f64::INFINITY);
            for (k, c) in centers.iter().enumerate() {
                let d = dist(i, c);
                if d.total_cmp(&best.1).is_lt() {
                    best = (k, d);
                }
            }
            let best = best.0;
            counts[best] += 1;
            for j in 0..d {
                sums[best][j] += z[(i, j)];
            }
        }
        for (k, c) in centers.iter_mut().enumerate() {
            // An emptied cluster keeps its centre rather than vanish.
            if counts[k] > 0 {
                for j in 0..d {
                    c[j] = sums[k][j] / counts[k] as f64;
                }
            }
        }
    }
    Mat::from_fn(centers.len(), d, |i, j| centers[i][j] / scale[j])
}

/// Indices of the first occurrence of each distinct row.
fn distinct_rows(x: MatRef<'_, f64>) -> Vec<usize> {
    let key = |i: usize| -> Vec<u64> { (0..x.ncols()).map(|j| x[(i, j)].to_bits()).collect() };
    let mut order: Vec<(Vec<u64>, usize)> = (0..x.nrows()).map(|i| (key(i), i)).collect();
    order.sort();
    order.dedup_by(|a, b| a.0 == b.0);
    let mut idx: Vec<usize> = order.into_iter().map(|(_, i)| i).collect();
    idx.sort_unstable();
    idx
}

/// The bound and its gradient negated, for the minimiser; `None` where
/// the bound cannot be evaluated.
fn negated(r: Result<(f64, Vec<f64>)>) -> Option<(f64, Vec<f64>)> {
    r.ok()
        .map(|(f, g)| (-f, g.into_iter().map(|v| -v).collect()))
}

/// Screens the restarts on a strided subsample of at most
/// `screening_samples` (method.md §9.3) and finishes the best survivors
/// there; returns the best state and the evaluations spent.
fn screen(
    kind: KernelKind,
    basis: &Basis,
    x: MatRef<'_, f64>,
    y: &[f64],
    bounds: &Bounds,
    starts: Vec<Vec<f64>>,
    options: &FitOptions,
) -> Result<(MinimizerState, usize)> {
    let sparse = options.sparse;
    let n = x.nrows();
    let stride = n.div_ceil(sparse.screening_samples.max(1)).max(1);
    let sub: Vec<usize> = (0..n).step_by(stride).collect();
    let x_sub = Mat::from_fn(sub.len(), x.ncols(), |i, j| x[(sub[i], j)]);
    let y_sub: Vec<f64> = sub.iter().map(|&i| y[i]).collect();
    let on_subsample =
        |p: &[f64]| negated(vfe_with_gradient(kind, basis, x_sub.as_ref(), &y_sub, p, 1));
    let tol = Tolerances::default();
    let threads = options.threads.max(1);
    let screened = parallel_map(starts, threads, |x0| {
        let mut s = MinimizerState::start(&on_subsample, bounds, x0)?;
        s.advance(&on_subsample, bounds, &tol, options.screening_iterations);
        Some(s)
    });
    let mut ranked: Vec<MinimizerState> = screened.into_iter().flatten().collect();
    if ranked.is_empty() {
        return Err(EngineError::Optimisation {
            reason: "the sparse bound could not be evaluated at any start".into(),
        });
    }
    ranked.sort_by(|a, b| a.f.total_cmp(&b.f));
    ranked.truncate(options.survivors.max(1));
    let finished = parallel_map(ranked, threads, |mut s| {
        s.advance(&on_subsample, bounds, &tol, tol.max_iterations);
        s
    });
    let evaluations: usize = finished.iter().map(|s| s.evaluations).sum();
    let best = finished
        .into_iter()
        .min_by(|a, b| a.f.total_cmp(&b.f))
        .ok_or_else(|| EngineError::Optimisation {
            reason: "every surviving start failed".into(),
        })?;
    Ok((best, evaluations))
}

/// Fits a sparse GP of `kind` on `data`: restarts screened on a strided
/// subsample, the best refined on the full bound, then conditioned on every
/// sample.
pub fn fit_sparse(
    data: &Dataset,
    kind: KernelKind,
    options: &FitOptions,
) -> Result<(GpModel, FitReport)> {
    let sparse = options.sparse;
    let normalization = Normalization::of(data.y(), "training outputs")?;
    let y: Vec<f64> = data.y().iter().map(|&v| normalization.forward(v)).collect();
    let x = data.x();
    let inducing = match kind {
        KernelKind::LinearSe => sparse.inducing.min(DEPARTURE_INDUCING),
        _ => sparse.inducing,
    };
    let basis = Basis::for_kernel(kind, || choose_inducing(x, inducing.max(1), options.seed));
    let bounds = log_bounds(kind, data);
    let starts = starting_points(kind, data, options);
    let threads = options.threads.max(1);
    let n_starts = options.restarts + 1;
    let (best, mut evaluations) = screen(kind, &basis, x, &y, &bounds, starts, options)?;
    let on_all = |p: &[f64]| negated(vfe_with_gradient(kind, &basis, x, &y, p, threads));
    let refine = Tolerances {
        relative_decrease: 1e-9,
        ..Tolerances::default()
    };
    let mut state = MinimizerState::start(&on_all, &bounds, best.x).ok_or_else(|| {
        EngineError::Optimisation {
            reason: "the sparse bound could not be evaluated on the full data".into(),
        }
    })?;
    state.advance(&on_all, &bounds, &refine, sparse.refine_iterations);
    evaluations += state.evaluations;
    let d = data.dim();
    let np = kind.n_params(d);
    let kernel = Kernel::from_log_params(kind, d, &state.x[..np]);
    let noise = state.x[np].exp();
    let jitter = jitter_for(&basis, &kernel);
    let summary = SparseSummary::of(&kernel, &basis, x, &y, threads)?;
    let posterior = SparsePosterior::new(&kernel, noise, basis, jitter, summary)?;
    let report = FitReport {
        log_marginal_likelihood: posterior.bound(),
        starts: n_starts,
        seed: options.seed,
        evaluations,
        jitter: posterior.jitter(),
        basis_size: Some(posterior.weights().len()),
    };
    let model = GpModel::sparse(kernel, noise, normalization, d, posterior)?
        .with_support(InputBox::of_measured(data));
    Ok((model, report))
}

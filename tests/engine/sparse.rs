//! Sparse sources (method.md §9) against the exact path and against
//! finite differences.

use std::sync::Arc;

use faer::Mat;
use travd_engine::base::data::{Dataset, Normalization};
use travd_engine::export::GpExport;
use travd_engine::gp::exact::{GpModel, lml_with_gradient};
use travd_engine::gp::sparse::{Basis, SparsePosterior, SparseSummary};
use travd_engine::hyper::fit::fit_gpr;
use travd_engine::hyper::options::FitOptions;
use travd_engine::hyper::options::SparseOptions;
use travd_engine::hyper::sparse::{choose_inducing, vfe_with_gradient};
use travd_engine::kernels::covariance::CovarianceFunction;
use travd_engine::kernels::kernel::{Kernel, KernelKind};
use travd_engine::kernels::linear::Linear;
use travd_engine::kernels::linear_se::LinearSe;
use travd_engine::kernels::squared_exponential::SquaredExponential;
use travd_engine::transfer::cv::ComponentCv;
use travd_engine::transfer::prior::TransferPrior;

use crate::helpers::{assert_close, slip_domain};

/// Inputs spread far enough apart (relative to the length scale) that
/// `K_UU` with U = X is well conditioned: the identity then holds to
/// rounding, not to the conditioning.
fn spread_source() -> (Dataset, Kernel, f64, Normalization) {
    let rows: Vec<Vec<f64>> = (0..14).map(|i| vec![2.1 * i as f64 + 0.3]).collect();
    let y: Vec<f64> = rows
        .iter()
        .map(|r| 1.0 / (1.0 + (-(r[0] - 15.0) / 3.0).exp()) + 0.02 * (r[0] * 1.7).sin())
        .collect();
    let data = Dataset::new(&rows, &y).unwrap();
    let norm = Normalization::of(data.y(), "source").unwrap();
    let kernel = Kernel::SquaredExponential(SquaredExponential {
        a1: 1.3,
        a2: vec![0.2],
    });
    (data, kernel, 0.03, norm)
}

fn normalised(data: &Dataset, norm: Normalization) -> Vec<f64> {
    data.y().iter().map(|&v| norm.forward(v)).collect()
}

fn sparse_at_data(data: &Dataset, kernel: &Kernel, noise: f64, norm: Normalization) -> GpModel {
    let basis = match kernel {
        Kernel::LinearSe(_) => Basis::LineAndInducing(data.x().to_owned()),
        _ => Basis::Inducing(data.x().to_owned()),
    };
    let y = normalised(data, norm);
    let summary = SparseSummary::of(kernel, &basis, data.x(), &y, 1).unwrap();
    let posterior = SparsePosterior::new(kernel, noise, basis, 0.0, summary).unwrap();
    GpModel::sparse(kernel.clone(), noise, norm, 1, posterior).unwrap()
}

fn query() -> Mat<f64> {
    Mat::from_fn(37, 1, |i, _| -3.0 + 0.9 * i as f64)
}

#[test]
fn inducing_inputs_at_the_data_give_the_exact_path() {
    let (data, kernel, noise, norm) = spread_source();
    sparse_at_data_equals_exact(data, kernel, noise, norm);
}

/// `linear_se`'s basis, the line's weights beside inducing inputs at the
/// data, is the exact GP too: `Q_ff = K_line + K_se (K_se)^-1 K_se`.
#[test]
fn the_line_beside_inducing_inputs_at_the_data_gives_the_exact_path() {
    let (data, _, noise, norm) = spread_source();
    let kernel = Kernel::LinearSe(LinearSe {
        a3: 0.4,
        a4: 0.003,
        a1: 1.3,
        a2: vec![0.2],
    });
    sparse_at_data_equals_exact(data, kernel, noise, norm);
}

fn sparse_at_data_equals_exact(data: Dataset, kernel: Kernel, noise: f64, norm: Normalization) {
    let exact = Arc::new(GpModel::new(data.clone(), kernel.clone(), noise, norm).unwrap());
    let sparse = Arc::new(sparse_at_data(&data, &kernel, noise, norm));
    // The bound's trace term vanishes: it is the exact log marginal likelihood.
    assert_close(
        "log marginal likelihood",
        &[sparse.log_marginal_likelihood()],
        &[exact.log_marginal_likelihood()],
        1e-8,
    );
    let (a, b) = (
        exact.predict(query().as_ref()).unwrap(),
        sparse.predict(query().as_ref()).unwrap(),
    );
    assert_close("source mean", &b.mean, &a.mean, 1e-8);
    assert_close(
        "source variance",
        &b.latent_variance,
        &a.latent_variance,
        1e-8,
    );

    // Transfer through the posterior: prior, conditioned component and CV.
    let target = slip_domain(12, 0.0, 6.0, 16.0, 0.03, 4);
    let pe = TransferPrior::new(exact, target.x()).unwrap();
    let ps = TransferPrior::new(sparse, target.x()).unwrap();
    assert_close("mu0", ps.mu0(), pe.mu0(), 1e-8);
    let (lambda, sigma_t) = (0.71, 0.04);
    let ce = pe.condition(lambda, sigma_t, target.y()).unwrap();
    let cs = ps.condition(lambda, sigma_t, target.y()).unwrap();
    let (e, s) = (
        ce.predict(query().as_ref()).unwrap(),
        cs.predict(query().as_ref()).unwrap(),
    );
    assert_close("transfer mean", &s.mean, &e.mean, 1e-8);
    assert_close("transfer variance", &s.variance, &e.variance, 1e-8);
    let cv_e = ComponentCv::new(&pe, target.y(), sigma_t, 5).unwrap();
    let cv_s = ComponentCv::new(&ps, target.y(), sigma_t, 5).unwrap();
    assert_close(
        "CV log densities",
        &cv_s.log_densities(lambda),
        &cv_e.log_densities(lambda),
        1e-8,
    );
}

#[test]
fn the_linear_kernel_weight_space_is_exact_at_any_size() {
    let data = slip_domain(300, 0.0, 28.0, 14.0, 0.05, 9);
    let norm = Normalization::of(data.y(), "power").unwrap();
    let kernel = Kernel::Linear(Linear { a3: 0.7, a4: 0.004 });
    let noise = 0.08;
    let exact = GpModel::new(data.clone(), kernel.clone(), noise, norm).unwrap();
    let y = normalised(&data, norm);
    let summary = SparseSummary::of(&kernel, &Basis::LinearWeights, data.x(), &y, 2).unwrap();
    let posterior =
        SparsePosterior::new(&kernel, noise, Basis::LinearWeights, 0.0, summary).unwrap();
    assert_eq!(posterior.weights().len(), 2);
    let sparse = GpModel::sparse(kernel, noise, norm, 1, posterior).unwrap();
    assert_close(
        "log marginal likelihood",
        &[sparse.log_marginal_likelihood()],
        &[exact.log_marginal_likelihood()],
        1e-9,
    );
    let (a, b) = (
        exact.predict(query().as_ref()).unwrap(),
        sparse.predict(query().as_ref()).unwrap(),
    );
    assert_close("mean", &b.mean, &a.mean, 1e-9);
    assert_close("variance", &b.latent_variance, &a.latent_variance, 1e-7);
}

#[test]
fn the_bound_is_below_the_exact_likelihood_and_its_gradient_is_analytic() {
    let data = slip_domain(160, 0.0, 28.0, 14.0, 0.05, 3);
    let norm = Normalization::of(data.y(), "slip").unwrap();
    let y = normalised(&data, norm);
    let u = choose_inducing(data.x(), 12, 5);
    assert_eq!(u.nrows(), 12);
    let cases = [
        (
            KernelKind::SquaredExponential,
            Basis::Inducing(u.clone()),
            vec![0.2, -4.0, -2.5],
        ),
        (
            KernelKind::Linear,
            Basis::LinearWeights,
            vec![-0.5, -5.0, -1.0],
        ),
        (
            KernelKind::LinearSe,
            Basis::LineAndInducing(u.clone()),
            vec![-0.5, -5.0, -0.8, -4.0, -2.5],
        ),
    ];
    for (kind, basis, p) in cases {
        let (f, g) = vfe_with_gradient(kind, &basis, data.x(), &y, &p, 2).unwrap();
        let (exact, _) = lml_with_gradient(kind, data.x(), &y, &p).unwrap();
        assert!(f <= exact + 1e-9, "{kind:?}: bound {f} above exact {exact}");
        for j in 0..p.len() {
            let h = 1e-5;
            let at = |delta: f64| {
                let mut q = p.clone();
                q[j] += delta;
                vfe_with_gradient(kind, &basis, data.x(), &y, &q, 1)
                    .unwrap()
                    .0
            };
            let fd = (at(h) - at(-h)) / (2.0 * h);
            assert!(
                (fd - g[j]).abs() < 1e-5 * (1.0 + fd.abs()),
                "{kind:?} parameter {j}: finite difference {fd}, analytic {}",
                g[j]
            );
        }
    }
}

#[test]
fn appending_samples_equals_summarising_them_all() {
    let data = slip_domain(500, 0.0, 28.0, 14.0, 0.05, 7);
    let norm = Normalization::of(data.y(), "slip").unwrap();
    let y = normalised(&data, norm);
    let kernel = Kernel::SquaredExponential(SquaredExponential {
        a1: 1.0,
        a2: vec![0.01],
    });
    let basis = Basis::Inducing(choose_inducing(data.x(), 20, 1));
    let all = SparseSummary::of(&kernel, &basis, data.x(), &y, 2).unwrap();
    let mut grown =
        SparseSummary::of(&kernel, &basis, data.x().subrows(0, 350), &y[..350], 1).unwrap();
    grown
        .append(&kernel, &basis, data.x().subrows(350, 150), &y[350..], 1)
        .unwrap();
    assert_eq!(grown.n, 500);
    let flat = |s: &SparseSummary| -> Vec<f64> {
        let m = s.b.len();
        let mut v: Vec<f64> = (0..m * m).map(|k| s.phi[(k / m, k % m)]).collect();
        v.extend(&s.b);
        v.extend([s.yty, s.trace_kff]);
        v
    };
    assert_close("summary", &flat(&grown), &flat(&all), 1e-12);
    let model = |s: SparseSummary| {
        let p = SparsePosterior::new(&kernel, 0.05, basis.clone(), 1e-6, s).unwrap();
        GpModel::sparse(kernel.clone(), 0.05, norm, 1, p).unwrap()
    };
    let (a, b) = (model(all), model(grown));
    let (pa, pb) = (
        a.predict(query().as_ref()).unwrap(),
        b.predict(query().as_ref()).unwrap(),
    );
    // K_UU's conditioning amplifies rounding of the sums, never more.
    assert_close("mean", &pb.mean, &pa.mean, 1e-7);
    assert_close("variance", &pb.variance, &pa.variance, 1e-7);
    assert_close(
        "bound",
        &[b.log_marginal_likelihood()],
        &[a.log_marginal_likelihood()],
        1e-10,
    );
}

#[test]
fn a_large_source_is_fitted_sparse_close_to_the_exact_fit_and_exports_round_trip() {
    let data = slip_domain(700, 0.0, 28.0, 14.0, 0.05, 11);
    let exact_options = FitOptions {
        restarts: 2,
        sparse: SparseOptions {
            threshold: usize::MAX,
            ..SparseOptions::default()
        },
        ..FitOptions::default()
    };
    let sparse_options = FitOptions {
        sparse: SparseOptions {
            threshold: 0,
            inducing: 48,
            ..SparseOptions::default()
        },
        ..exact_options
    };
    let (exact, er) =
        fit_gpr(data.clone(), KernelKind::SquaredExponential, &exact_options).unwrap();
    let (sparse, sr) = fit_gpr(data, KernelKind::SquaredExponential, &sparse_options).unwrap();
    assert_eq!(er.basis_size, None);
    assert_eq!(sr.basis_size, Some(48));
    assert!(sparse.data().is_none(), "a sparse source keeps no samples");
    assert_eq!(sparse.n_training(), 700);
    // The bound is within 1% of the exact optimum and below it.
    assert!(sr.log_marginal_likelihood <= er.log_marginal_likelihood + 1e-6);
    assert!(
        sr.log_marginal_likelihood
            >= er.log_marginal_likelihood - 0.01 * er.log_marginal_likelihood.abs(),
        "bound {} vs exact {}",
        sr.log_marginal_likelihood,
        er.log_marginal_likelihood
    );
    let q = query();
    let (a, b) = (
        exact.predict(q.as_ref()).unwrap(),
        sparse.predict(q.as_ref()).unwrap(),
    );
    for i in 0..q.nrows() {
        let sd = a.variance[i].sqrt();
        assert!(
            (a.mean[i] - b.mean[i]).abs() < 0.1 * sd,
            "mean at {}: {} vs {} (sd {sd})",
            q[(i, 0)],
            a.mean[i],
            b.mean[i]
        );
        assert!(
            (b.variance[i] / a.variance[i] - 1.0).abs() < 0.1,
            "variance at {}",
            q[(i, 0)]
        );
    }
    // The export rebuilds the posterior exactly, without the samples.
    let export = GpExport::of(&sparse);
    let json = serde_json::to_string(&export).unwrap();
    assert!(json.contains("\"sparse\"") && !json.contains("\"data\""));
    let back: GpExport = serde_json::from_str(&json).unwrap();
    let rebuilt = back.to_model().unwrap();
    let c = rebuilt.predict(q.as_ref()).unwrap();
    assert_close("rebuilt mean", &c.mean, &b.mean, 1e-12);
    assert_close("rebuilt variance", &c.variance, &b.variance, 1e-12);
    assert_eq!(rebuilt.kernel().log_params(), sparse.kernel().log_params());
}

//! method.md §8's fast path against the literal block-matrix formulas.

use faer::Mat;
use travd_engine::gp::exact::GpModel;
use travd_engine::kernels::covariance::CovarianceFunction;
use travd_engine::transfer::cv::ComponentCv;
use travd_engine::transfer::direct::log_densities_direct;
use travd_engine::transfer::direct::{block_covariance, predict_direct};
use travd_engine::transfer::prior::TransferPrior;

use crate::helpers::{assert_close, fixed_source, slip_domain};

fn query() -> Mat<f64> {
    Mat::from_fn(41, 1, |i, _| -2.0 + 0.8 * i as f64)
}

#[test]
fn target_marginal_is_the_schur_complement_of_the_joint() {
    let source = fixed_source(80, 15.0, 1);
    let target = slip_domain(15, 0.0, 6.0, 17.0, 0.04, 2);
    let prior = TransferPrior::new(source.clone(), target.x()).unwrap();
    let (lambda, noise_t) = (0.73, 0.015);
    // Direct: condition the joint block matrix on y_S with a general LU solve.
    let c = block_covariance(&source, target.x(), lambda, noise_t).unwrap();
    let source_data = source.data().unwrap();
    let ns = source_data.len();
    let nt = target.len();
    let c_ss = Mat::from_fn(ns, ns, |i, j| c[(i, j)]);
    let c_st = Mat::from_fn(ns, nt, |i, j| c[(i, ns + j)]);
    let lu = c_ss.partial_piv_lu();
    use faer::linalg::solvers::Solve;
    let sol = lu.solve(&c_st);
    let norm = source.normalization();
    let y_s = Mat::from_fn(ns, 1, |i, _| norm.forward(source_data.y()[i]));
    let w = lu.solve(&y_s);
    let b = prior
        .b_matrix(lambda, noise_t)
        .expect("a small target is held exactly");
    for i in 0..nt {
        let mean_direct: f64 = (0..ns).map(|k| c_st[(k, i)] * w[(k, 0)]).sum();
        assert_close(
            "marginal mean",
            &[lambda * prior.mu0()[i]],
            &[mean_direct],
            1e-9,
        );
        for j in 0..nt {
            let cov_direct =
                c[(ns + i, ns + j)] - (0..ns).map(|k| c_st[(k, i)] * sol[(k, j)]).sum::<f64>();
            assert_close("marginal covariance", &[b[(i, j)]], &[cov_direct], 1e-9);
        }
    }
}

#[test]
fn fast_prediction_equals_block_matrix_prediction() {
    let source = fixed_source(120, 14.0, 3);
    let target = slip_domain(20, 0.0, 8.0, 18.0, 0.05, 4);
    let prior = TransferPrior::new(source.clone(), target.x()).unwrap();
    let x = query();
    for &(lambda, sigma_t) in &[(0.9, 0.05), (-0.4, 0.1), (0.0, 0.03), (1.0, 0.2)] {
        let fast = prior.condition(lambda, sigma_t, target.y()).unwrap();
        let (m_fast, v_fast) = fast.predict_normalised(x.as_ref()).unwrap();
        let (m_direct, v_direct) =
            predict_direct(&source, target.x(), target.y(), lambda, sigma_t, x.as_ref()).unwrap();
        assert_close("mean", &m_fast, &m_direct, 1e-9);
        assert_close("variance", &v_fast, &v_direct, 1e-9);
    }
}

#[test]
fn cv_densities_by_eigendecomposition_equal_block_matrix_folds() {
    let source = fixed_source(90, 15.0, 5);
    let target = slip_domain(23, 0.0, 6.0, 16.0, 0.05, 6);
    let prior = TransferPrior::new(source, target.x()).unwrap();
    for sigma_t in [0.02, 0.08] {
        let cv = ComponentCv::new(&prior, target.y(), sigma_t, 5).unwrap();
        for lambda in [-0.9, 0.0, 0.5, 0.95, 1.0] {
            let fast = cv.log_densities(lambda);
            let direct = log_densities_direct(&prior, target.y(), sigma_t, 5, lambda).unwrap();
            assert_close("cv log density", &fast, &direct, 1e-9);
        }
    }
}

#[test]
fn streamed_target_sample_extends_the_prior_exactly() {
    let source = fixed_source(70, 15.0, 7);
    let target = slip_domain(12, 0.0, 6.0, 16.0, 0.05, 8);
    let first: Vec<usize> = (0..11).collect();
    let mut grown = TransferPrior::new(source.clone(), target.subset(&first).unwrap().x()).unwrap();
    grown.push_target(&target.row(11)).unwrap();
    let rebuilt = TransferPrior::new(source, target.x()).unwrap();
    assert_close("mu0", grown.mu0(), rebuilt.mu0(), 1e-12);
    let flat = |m: faer::MatRef<'_, f64>| {
        (0..m.nrows())
            .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
            .collect::<Vec<_>>()
    };
    assert_close(
        "G",
        &flat(grown.g().unwrap()),
        &flat(rebuilt.g().unwrap()),
        1e-12,
    );
    assert_close(
        "K_TT",
        &flat(grown.k_tt().unwrap()),
        &flat(rebuilt.k_tt().unwrap()),
        1e-12,
    );
    let x = query();
    let a = grown
        .condition(0.8, 0.05, target.y())
        .unwrap()
        .predict(x.as_ref())
        .unwrap();
    let b = rebuilt
        .condition(0.8, 0.05, target.y())
        .unwrap()
        .predict(x.as_ref())
        .unwrap();
    assert_close("mean after push", &a.mean, &b.mean, 1e-12);
}

#[test]
fn lambda_zero_is_a_target_only_gpr_with_source_hyperparameters() {
    let source = fixed_source(100, 15.0, 9);
    let target = slip_domain(18, 0.0, 10.0, 12.0, 0.05, 10);
    let sigma_t = 0.07;
    let prior = TransferPrior::new(source.clone(), target.x()).unwrap();
    let tgpr = prior.condition(0.0, sigma_t, target.y()).unwrap();
    let norm = source.normalization();
    let alone = GpModel::new(
        target.clone(),
        source.kernel().clone(),
        (sigma_t / norm.std).powi(2),
        norm,
    )
    .unwrap();
    let x = query();
    let a = tgpr.predict(x.as_ref()).unwrap();
    let b = alone.predict(x.as_ref()).unwrap();
    assert_close("mean", &a.mean, &b.mean, 1e-9);
    assert_close(
        "latent variance",
        &a.latent_variance,
        &b.latent_variance,
        1e-9,
    );
    assert_close("observation variance", &a.variance, &b.variance, 1e-9);
}

#[test]
fn lambda_one_with_source_noise_is_a_gpr_on_pooled_data() {
    let source = fixed_source(100, 15.0, 11);
    let target = slip_domain(18, 0.0, 10.0, 15.0, 0.05, 12);
    let norm = source.normalization();
    let sigma_s = source.noise_variance().sqrt() * norm.std;
    let prior = TransferPrior::new(source.clone(), target.x()).unwrap();
    let tgpr = prior.condition(1.0, sigma_s, target.y()).unwrap();
    let pooled = source.data().unwrap().concat(&target).unwrap();
    let gp = GpModel::new(
        pooled,
        source.kernel().clone(),
        source.noise_variance(),
        norm,
    )
    .unwrap();
    let x = query();
    let a = tgpr.predict(x.as_ref()).unwrap();
    let b = gp.predict(x.as_ref()).unwrap();
    assert_close("mean", &a.mean, &b.mean, 1e-9);
    assert_close(
        "latent variance",
        &a.latent_variance,
        &b.latent_variance,
        1e-9,
    );
    // And the kernel really is the source's: k(x,x) = a1 at every point.
    assert!(
        source
            .kernel()
            .diag(x.as_ref())
            .iter()
            .all(|&k| (k - 1.1).abs() < 1e-15)
    );
}

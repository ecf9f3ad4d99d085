//! A sample repeated exactly is two observations of the same point: a data
//! set given twice with twice the noise variance is the data set given
//! once (two observations of noise variance 2 s2 carry the precision of
//! one of s2), so the posteriors agree.

use faer::Mat;
use travd_engine::base::data::Dataset;
use travd_engine::base::data::Normalization;
use travd_engine::gp::exact::GpModel;
use travd_engine::kernels::kernel::Kernel;
use travd_engine::kernels::squared_exponential::SquaredExponential;

use crate::helpers::{assert_close, slip_domain};

#[test]
fn every_sample_twice_at_twice_the_noise_is_every_sample_once() {
    let once = slip_domain(30, 0.0, 20.0, 14.0, 0.03, 41);
    let rows = once.rows();
    let twice_rows: Vec<Vec<f64>> = rows.iter().chain(&rows).cloned().collect();
    let twice_y: Vec<f64> = once.y().iter().chain(once.y()).copied().collect();
    let twice = Dataset::new(&twice_rows, &twice_y).expect("repeated samples are data");
    assert_eq!(twice.len(), 2 * once.len());

    let norm = Normalization::of(once.y(), "slip").unwrap();
    let kernel = Kernel::SquaredExponential(SquaredExponential {
        a1: 1.1,
        a2: vec![0.006],
    });
    let s2 = 0.02;
    let single = GpModel::new(once, kernel.clone(), s2, norm).unwrap();
    let double = GpModel::new(twice, kernel, 2.0 * s2, norm).unwrap();
    let x = Mat::from_fn(9, 1, |i, _| 3.0 * i as f64);
    let (m1, v1) = single.predict_normalised(x.as_ref()).unwrap();
    let (m2, v2) = double.predict_normalised(x.as_ref()).unwrap();
    assert_close("latent mean", &m2, &m1, 1e-9);
    assert_close("latent variance", &v2, &v1, 1e-9);
}

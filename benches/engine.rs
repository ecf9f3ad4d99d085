//! Engine benchmarks (criterion): reference fits, MS-TGPR learning by the
//! fast path of method.md §8 against the direct block-matrix path, and
//! prediction with the full distribution: 10,000 points of a paper model,
//! and one point and 10,000 points of a `marginal` model (four sources,
//! five lambda values each) and of the default
//! `marginal_open` one, whose every component comes twice (fitted and
//! grown target noise, method.md §10.2): the service's query path. A
//! retrain of the default method at 100 to 10,000 target samples shows how
//! a mission's retrain grows with its samples, from scratch and as the next
//! batch's retrain that starts from the last model.
//!
//! `cargo bench --bench engine`; docs/benchmarks.md's table was measured with it.

use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Mat;
use travd_engine::base::data::Dataset;
use travd_engine::base::rng::SeededRng;
use travd_engine::hyper::fit::fit_gpr;
use travd_engine::hyper::options::FitOptions;
use travd_engine::kernels::kernel::KernelKind;
use travd_engine::learning::calibrated::{LearningMethod, RECOMMENDED};
use travd_engine::learning::search::{CvPath, LearningOptions, SourceModel, WarmStart, learn};
use travd_engine::mixture::summary::summarize;

fn slip_domain(n: usize, lo: f64, hi: f64, mid: f64, seed: u64) -> Dataset {
    let mut rng = SeededRng::new(seed);
    let rows: Vec<Vec<f64>> = (0..n).map(|_| vec![rng.uniform_in(lo, hi)]).collect();
    let y: Vec<f64> = rows
        .iter()
        .map(|r| 1.0 / (1.0 + (-(r[0] - mid) / 3.0).exp()) + 0.05 * rng.normal())
        .collect();
    Dataset::new(&rows, &y).expect("valid")
}

fn sources() -> Vec<SourceModel> {
    (0..8)
        .map(|i| {
            let data = slip_domain(200, 0.0, 28.0, 8.0 + 2.5 * i as f64, 100 + i as u64);
            let (model, _) = fit_gpr(data, KernelKind::SquaredExponential, &FitOptions::default())
                .expect("fits");
            SourceModel {
                name: format!("s{i}"),
                model: Arc::new(model),
            }
        })
        .collect()
}

fn reference_fit(c: &mut Criterion) {
    let mut group = c.benchmark_group("reference_fit");
    group.sample_size(10);
    for (n, restarts) in [(200, 10), (1000, 2), (2000, 2)] {
        let data = slip_domain(n, 0.0, 28.0, 15.0, n as u64);
        let options = FitOptions {
            restarts,
            ..Default::default()
        };
        let (_, report) =
            fit_gpr(data.clone(), KernelKind::SquaredExponential, &options).expect("fits");
        eprintln!(
            "reference_fit n={n} restarts={restarts}: lml {:.4}, {} evaluations",
            report.log_marginal_likelihood, report.evaluations
        );
        group.bench_with_input(
            BenchmarkId::new(format!("restarts_{restarts}"), n),
            &data,
            |b, data| {
                b.iter(|| {
                    fit_gpr(
                        black_box(data.clone()),
                        KernelKind::SquaredExponential,
                        &options,
                    )
                    .expect("fits")
                })
            },
        );
    }
    group.finish();
}

fn learning(c: &mut Criterion) {
    let sources = sources();
    let target = slip_domain(30, 0.0, 5.0, 14.0, 7);
    let mut group = c.benchmark_group("mstgpr_learning_8x200_nT30_200x12x5");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));
    for (label, threshold, path) in [
        ("fast_lam_th_0.8", 0.8, CvPath::Fast),
        ("fast_all_components", -1.0, CvPath::Fast),
        ("direct_lam_th_0.8", 0.8, CvPath::Direct),
    ] {
        let options = LearningOptions {
            lambda_threshold: threshold,
            path,
            ..Default::default()
        };
        group.bench_function(label, |b| {
            b.iter(|| learn(black_box(&sources), &target, &options).expect("learns"))
        });
    }
    group.finish();
}

/// A mission's retrain as the service runs it (source models cached): the
/// default method, four sources, targets of 100 to 10,000 samples on gentle
/// slopes, whose CV runs over a target basis above 64 (method.md §8.3).
fn retrain_by_target_size(c: &mut Criterion) {
    let sources: Vec<SourceModel> = sources().into_iter().step_by(2).collect();
    let mut group = c.benchmark_group("retrain_marginal_open_4x200");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));
    let options = LearningOptions {
        method: RECOMMENDED,
        ..Default::default()
    };
    for n in [100, 400, 2000, 10_000] {
        let target = slip_domain(n, -2.0, 8.0, 14.0, n as u64);
        group.bench_with_input(BenchmarkId::new("n_target", n), &target, |b, target| {
            b.iter(|| learn(black_box(&sources), target, &options).expect("learns"))
        });
        // The next retrain of the same mission, after a batch of 20: its
        // sigma_T search starts from the last model's (method.md §8.5).
        if n > 64 {
            let last = learn(&sources, &target, &options).expect("learns");
            let grown = slip_domain(n + 20, -2.0, 8.0, 14.0, n as u64);
            let warm = LearningOptions {
                warm_start: Some(WarmStart {
                    sigma_t: last.sigma_t,
                    full_search_samples: last.full_search_samples,
                }),
                ..options.clone()
            };
            group.bench_with_input(BenchmarkId::new("next_batch", n), &grown, |b, grown| {
                b.iter(|| {
                    let next = learn(black_box(&sources), grown, &warm).expect("learns");
                    assert_eq!(
                        next.full_search_samples, n,
                        "searched around the last model"
                    );
                    next
                })
            });
        }
    }
    group.finish();
}

fn prediction(c: &mut Criterion) {
    let sources = sources();
    let target = slip_domain(30, 0.0, 5.0, 14.0, 7);
    let options = LearningOptions {
        lambda_threshold: -1.0,
        ..Default::default()
    };
    let model = learn(&sources, &target, &options).expect("learns").model;
    let x = Mat::from_fn(10_000, 1, |i, _| 30.0 * i as f64 / 9_999.0);
    let mut group = c.benchmark_group("predict_10000_points_8_components");
    group.sample_size(10);
    group.bench_function("full_distribution", |b| {
        b.iter(|| {
            let p = model.predict(black_box(x.as_ref())).expect("predicts");
            summarize(&p, x.as_ref(), Some(0.6))
        })
    });
    group.finish();
}

/// Models as a mission has them: four sources, lam_th 0.8, each source a
/// mixture over five lambda values; `marginal` and the
/// default.
fn marginal_prediction(c: &mut Criterion) {
    for method in [LearningMethod::Marginal, RECOMMENDED] {
        method_prediction(c, method);
    }
}

fn method_prediction(c: &mut Criterion, method: LearningMethod) {
    let sources: Vec<SourceModel> = sources().into_iter().take(4).collect();
    let target = slip_domain(30, 0.0, 5.0, 14.0, 7);
    let options = LearningOptions {
        method,
        ..Default::default()
    };
    let model = learn(&sources, &target, &options).expect("learns").model;
    let one = Mat::from_fn(1, 1, |_, _| 18.0);
    let components = model
        .predict(one.as_ref())
        .expect("predicts")
        .components
        .len();
    let name = method.name();
    eprintln!("{name} model: {components} components");
    let many = Mat::from_fn(10_000, 1, |i, _| 30.0 * i as f64 / 9_999.0);
    let mut group = c.benchmark_group(format!("predict_{name}_{components}_components"));
    group.bench_function("one_point", |b| {
        b.iter(|| {
            let p = model.predict(black_box(one.as_ref())).expect("predicts");
            summarize(&p, one.as_ref(), Some(0.6))
        })
    });
    // The split of the above: the components' Gaussians alone.
    group.bench_function("one_point_components_only", |b| {
        b.iter(|| model.predict(black_box(one.as_ref())).expect("predicts"))
    });
    group.sample_size(10);
    group.bench_function("10000_points_components_only", |b| {
        b.iter(|| model.predict(black_box(many.as_ref())).expect("predicts"))
    });
    let pm = model.predict(many.as_ref()).expect("predicts");
    group.bench_function("10000_points_summary_only", |b| {
        b.iter(|| summarize(black_box(&pm), many.as_ref(), Some(0.6)))
    });
    group.bench_function("10000_points", |b| {
        b.iter(|| {
            let p = model.predict(black_box(many.as_ref())).expect("predicts");
            summarize(&p, many.as_ref(), Some(0.6))
        })
    });
    group.finish();
}

criterion_group!(
    benches,
    reference_fit,
    learning,
    retrain_by_target_size,
    prediction,
    marginal_prediction
);
criterion_main!(benches);

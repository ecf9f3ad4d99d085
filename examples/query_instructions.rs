//! The query path's work in instructions, for `valgrind --tool=callgrind`:
//! builds the engine bench's model (four sources of 200, 30 target
//! samples; `marginal`'s 19 components unless another method is named),
//! then predicts 10,000 points `reps` times on one thread, with the
//! per-point summaries (`summary`) or without (`components`). The difference of the two counts over `reps` is the
//! summary's cost; wall time on a shared machine is not (see docs/benchmarks.md,
//! Performance section).
//!
//! `cargo build --release --example query_instructions`, then
//! `valgrind --tool=callgrind target/release/examples/query_instructions summary 4`
//! (or `... summary 4 marginal_open`, the default method).

use std::sync::Arc;

use faer::Mat;
use travd_engine::base::data::Dataset;
use travd_engine::base::parallel::set_thread_budget;
use travd_engine::base::rng::SeededRng;
use travd_engine::hyper::fit::fit_gpr;
use travd_engine::hyper::options::FitOptions;
use travd_engine::kernels::kernel::KernelKind;
use travd_engine::learning::calibrated::LearningMethod;
use travd_engine::learning::search::{LearningOptions, SourceModel, learn};
use travd_engine::mixture::summary::summarize;

/// The engine bench's synthetic sigmoid slip domain.
fn slip_domain(n: usize, lo: f64, hi: f64, mid: f64, seed: u64) -> Dataset {
    let mut rng = SeededRng::new(seed);
    let rows: Vec<Vec<f64>> = (0..n).map(|_| vec![rng.uniform_in(lo, hi)]).collect();
    let y: Vec<f64> = rows
        .iter()
        .map(|r| 1.0 / (1.0 + (-(r[0] - mid) / 3.0).exp()) + 0.05 * rng.normal())
        .collect();
    Dataset::new(&rows, &y).expect("valid")
}

fn main() {
    let mut args = std::env::args().skip(1);
    let with_summary = match args.next().as_deref() {
        Some("summary") => true,
        Some("components") => false,
        _ => {
            eprintln!("usage: query_instructions summary|components [reps [method]]");
            std::process::exit(2);
        }
    };
    let reps: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(1);
    let method = match args.next() {
        None => LearningMethod::Marginal,
        Some(name) => LearningMethod::parse(&name).unwrap_or_else(|| {
            eprintln!("unknown method {name:?}");
            std::process::exit(2);
        }),
    };
    set_thread_budget(1);
    let sources: Vec<SourceModel> = (0..4)
        .map(|i| {
            let data = slip_domain(200, 0.0, 28.0, 8.0 + 2.5 * i as f64, 100 + i as u64);
            let (model, _) = fit_gpr(data, KernelKind::SquaredExponential, &FitOptions::default())
                .expect("fits");
            SourceModel {
                name: format!("s{i}"),
                model: Arc::new(model),
            }
        })
        .collect();
    let target = slip_domain(30, 0.0, 5.0, 14.0, 7);
    let options = LearningOptions {
        method,
        ..Default::default()
    };
    let model = learn(&sources, &target, &options).expect("learns").model;
    let points = Mat::from_fn(10_000, 1, |i, _| 30.0 * i as f64 / 9_999.0);
    let mut upper = 0.0;
    let mut components = 0;
    for _ in 0..reps {
        let prediction = model.predict(points.as_ref()).expect("predicts");
        components = prediction.components.len();
        if with_summary {
            upper += summarize(&prediction, points.as_ref(), Some(0.6))[5_000].interval95[1];
        }
    }
    // Printed so the work cannot be optimised away.
    println!("{reps} reps of {components} components, sum of one point's upper bound {upper}");
}

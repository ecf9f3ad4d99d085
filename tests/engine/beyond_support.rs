//! Honest numbers beyond the data (method.md §12): with every demo source
//! cut at 15 degrees and each surface in turn the target, trained below 5
//! degrees, the default method's 95% interval at the target's points above
//! 15 degrees (beyond every source's data, so flagged `extrapolated`)
//! covers at least 90% of them. travd answers such points by default,
//! flagged; this is what makes that answer honest.

use travd::evaluation::context::EvaluationContext;
use travd::evaluation::protocol::slope_split_on;
use travd::samples::Index;
use travd::samples::csv::parse_samples;
use travd::samples::selection::domains;
use travd_engine::kernels::kernel::KernelKind;
use travd_engine::learning::calibrated::LearningMethod;
use travd_engine::learning::search::{LearningOptions, learn};

/// Sources are driven up to this slope (degrees).
const SOURCE_MAX_DEG: f64 = 15.0;
/// The target's training samples lie below this slope (degrees).
const TRAIN_MAX_DEG: f64 = 5.0;

/// Covered and total test points of `index` over every target.
fn coverage_beyond_the_sources(index: Index) -> (usize, usize) {
    let all = parse_samples(travd::app::DEMO_LIBRARY).unwrap();
    // Anchors are artificial knowledge every library carries; they stay.
    let truncated: Vec<_> = all
        .iter()
        .filter(|s| s.anchor || s.pitch_deg <= SOURCE_MAX_DEG)
        .cloned()
        .collect();
    let ctx = EvaluationContext::new(&truncated, 0).with_power_kernel(KernelKind::LinearSe);
    let names = domains(&all);
    let (mut covered, mut total) = (0, 0);
    for target in &names {
        let others: Vec<&String> = names.iter().filter(|d| *d != target).collect();
        let sources = ctx.sources(&others, index).unwrap();
        let split = slope_split_on(&all, target, index, TRAIN_MAX_DEG, ctx.features()).unwrap();
        let beyond: Vec<usize> = (0..split.test.len())
            .filter(|&i| split.test.x()[(i, 0)] > SOURCE_MAX_DEG)
            .collect();
        let test = split.test.subset(&beyond).unwrap();
        let options = LearningOptions {
            method: LearningMethod::MarginalOpen,
            ..LearningOptions::default()
        };
        let learned = learn(&sources, &split.train, &options).unwrap();
        let prediction = learned.model.predict(test.x()).unwrap();
        for (i, &y) in test.y().iter().enumerate() {
            assert!(
                prediction.support[i].extrapolated,
                "{target} at {}: {:?}",
                test.x()[(i, 0)],
                prediction.support[i]
            );
            let (lo, hi) = prediction.observation(i).central_interval(0.95);
            covered += usize::from(lo <= y && y <= hi);
        }
        total += test.len();
    }
    (covered, total)
}

#[test]
fn the_default_interval_beyond_every_source_covers_at_least_90_percent() {
    for index in [Index::Slip, Index::Power] {
        let (covered, total) = coverage_beyond_the_sources(index);
        let share = covered as f64 / total as f64;
        println!(
            "{}: {covered} of {total} points beyond every source covered ({:.1}%)",
            index.name(),
            100.0 * share
        );
        assert!(total > 300, "{}: only {total} test points", index.name());
        assert!(share >= 0.90, "{}: {covered} of {total}", index.name());
    }
}

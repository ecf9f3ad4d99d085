//! A retrain that starts its sigma_T search from the last model's (method.md
//! §8.5): it finds the whole grid's optimum again when the optimum has not
//! moved, and goes back to the whole grid when the target has doubled, when
//! the optimum has left the bracket, or when the target is small.

use travd_engine::base::data::Dataset;
use travd_engine::learning::calibrated::RECOMMENDED;
use travd_engine::learning::search::{
    LearningOptions, LearningResult, SourceModel, WarmStart, learn,
};

use crate::helpers::{fitted_source, slip_domain};

fn sources() -> Vec<SourceModel> {
    vec![
        fitted_source("early", 80, 9.0, 21),
        fitted_source("near", 80, 13.0, 22),
        fitted_source("late", 80, 24.0, 23),
    ]
}

fn learned(sources: &[SourceModel], target: &Dataset, warm: Option<WarmStart>) -> LearningResult {
    let options = LearningOptions {
        method: RECOMMENDED,
        warm_start: warm,
        ..Default::default()
    };
    learn(sources, target, &options).expect("learns")
}

fn warm(sigma_t: f64, full_search_samples: usize) -> Option<WarmStart> {
    Some(WarmStart {
        sigma_t,
        full_search_samples,
    })
}

/// The same search result, bit for bit.
fn assert_same(a: &LearningResult, b: &LearningResult) {
    assert_eq!(a.sigma_t.to_bits(), b.sigma_t.to_bits());
    assert_eq!(a.objective.to_bits(), b.objective.to_bits());
    assert_eq!(a.lambdas, b.lambdas);
    assert_eq!(a.full_search_samples, b.full_search_samples);
}

#[test]
fn a_grown_target_searched_around_its_last_optimum_matches_the_whole_grid() {
    let sources = sources();
    let first = learned(&sources, &slip_domain(300, -2.0, 8.0, 13.0, 0.04, 31), None);
    assert_eq!(first.full_search_samples, 300);
    let grown = slip_domain(450, -2.0, 8.0, 13.0, 0.04, 32);
    let full = learned(&sources, &grown, None);
    let local = learned(&sources, &grown, warm(first.sigma_t, 300));
    // The local search says it was one: the last whole-grid search stands.
    assert_eq!(local.full_search_samples, 300);
    assert_eq!(full.full_search_samples, 450);
    // The local search stops at a step of 0.1% of sigma_T: 0.05% from the
    // whole grid's here, 1.1e-4 nats below its objective over 450 samples.
    assert!(
        (local.sigma_t / full.sigma_t).ln().abs() < 5e-3,
        "sigma_T {} vs {}",
        local.sigma_t,
        full.sigma_t
    );
    assert!(
        (full.objective - local.objective).abs() < 1e-3,
        "objective {} vs {}",
        local.objective,
        full.objective
    );
    let pitches = faer::Mat::from_fn(3, 1, |i, _| [4.0, 14.0, 24.0][i]);
    let (a, b) = (
        local.model.predict(pitches.as_ref()).expect("predicts"),
        full.model.predict(pitches.as_ref()).expect("predicts"),
    );
    for i in 0..3 {
        let (a, b) = (a.observation(i), b.observation(i));
        let sd = b.variance().sqrt();
        assert!(
            (a.mean() - b.mean()).abs() < 0.02 * sd,
            "point {i}: mean {} vs {} (sd {sd})",
            a.mean(),
            b.mean()
        );
        assert!(
            (a.variance().sqrt() / sd - 1.0).abs() < 0.02,
            "point {i}: sd {} vs {sd}",
            a.variance().sqrt()
        );
    }
}

#[test]
fn a_target_that_doubled_since_its_last_whole_grid_search_searches_it_again() {
    let sources = sources();
    let target = slip_domain(400, -2.0, 8.0, 13.0, 0.04, 33);
    let full = learned(&sources, &target, None);
    let started = learned(&sources, &target, warm(full.sigma_t, 200));
    assert_same(&started, &full);
}

#[test]
fn an_optimum_beyond_the_bracket_sends_the_search_back_to_the_grid() {
    let sources = sources();
    let target = slip_domain(300, -2.0, 8.0, 13.0, 0.04, 34);
    let full = learned(&sources, &target, None);
    // Fifty times the optimum: the bracket's lower end beats its start.
    let started = learned(&sources, &target, warm(50.0 * full.sigma_t, 290));
    assert_same(&started, &full);
}

#[test]
fn a_small_target_always_searches_the_whole_grid() {
    let sources = sources();
    let target = slip_domain(60, -2.0, 8.0, 13.0, 0.04, 35);
    let full = learned(&sources, &target, None);
    let started = learned(&sources, &target, warm(full.sigma_t, 50));
    assert_same(&started, &full);
}

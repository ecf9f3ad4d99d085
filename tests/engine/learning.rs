//! MS-TGPR learning (method.md §5): the fast CV path reaches exactly the
//! direct path's objective, the search is seeded, and the learned model
//! prefers the source that generated the target.

use travd_engine::learning::search::{CvPath, LearningOptions, SigmaGrid, learn};
use travd_engine::mixture::mstgpr::softmax_weights;

use crate::helpers::{fitted_source, slip_domain};

fn small_options(path: CvPath) -> LearningOptions {
    LearningOptions {
        lambda_candidates: 12,
        sigma_grid: SigmaGrid::Auto { points: 3 },
        lambda_threshold: 0.0,
        path,
        ..Default::default()
    }
}

#[test]
fn fast_and_direct_paths_reach_the_same_objective() {
    let sources = vec![
        fitted_source("early", 60, 10.0, 1),
        fitted_source("late", 60, 22.0, 2),
    ];
    let target = slip_domain(16, 0.0, 8.0, 11.0, 0.05, 3);
    let fast = learn(&sources, &target, &small_options(CvPath::Fast)).unwrap();
    let direct = learn(&sources, &target, &small_options(CvPath::Direct)).unwrap();
    assert!(
        (fast.objective - direct.objective).abs() <= 1e-9 * fast.objective.abs().max(1.0),
        "{} vs {}",
        fast.objective,
        direct.objective
    );
    assert_eq!(fast.lambdas, direct.lambdas);
    assert_eq!(fast.sigma_t, direct.sigma_t);
}

#[test]
fn search_is_reproducible_and_records_itself() {
    let sources = vec![
        fitted_source("a", 50, 12.0, 4),
        fitted_source("b", 50, 20.0, 5),
    ];
    let target = slip_domain(14, 0.0, 6.0, 13.0, 0.05, 6);
    let opts = LearningOptions {
        seed: 99,
        ..Default::default()
    };
    let one = learn(&sources, &target, &opts).unwrap();
    let two = learn(
        &sources,
        &target,
        &LearningOptions {
            threads: 1,
            ..opts.clone()
        },
    )
    .unwrap();
    assert_eq!(one.objective, two.objective);
    assert_eq!(one.lambdas, two.lambdas);
    assert_eq!(one.seed, 99);
    assert_eq!(one.lambda_candidates, 200);
    assert_eq!(one.sigma_grid.len(), 12);
    assert_eq!(one.folds, 5);
    assert!(one.sigma_grid.contains(&one.sigma_t));
    let weights: f64 = one.model.sources().iter().map(|s| s.weight).sum();
    assert!((weights - 1.0).abs() < 1e-12);
    // Weights are softmax over the passing lambdas.
    let expected = softmax_weights(&one.lambdas, 0.8).unwrap();
    for (s, w) in one.model.sources().iter().zip(expected) {
        assert_eq!(s.weight, w);
    }
}

#[test]
fn learned_model_predicts_the_steep_slopes_of_a_similar_source() {
    // The target follows the "early" curve; only gentle slopes are observed.
    let sources = vec![
        fitted_source("early", 80, 12.0, 7),
        fitted_source("late", 80, 24.0, 8),
    ];
    let target = slip_domain(20, 0.0, 5.0, 12.0, 0.03, 9);
    let result = learn(
        &sources,
        &target,
        &LearningOptions {
            lambda_threshold: -1.0,
            ..Default::default()
        },
    )
    .unwrap();
    let w = result.model.sources();
    assert!(w[0].weight > w[1].weight, "{w:?}");
    let x = faer::Mat::from_fn(1, 1, |_, _| 14.0);
    let p = result.model.predict(x.as_ref()).unwrap().observation(0);
    // True slip at 14 deg on the early curve is 0.66; on the late one 0.03.
    assert!(p.mean() > 0.4, "mean {}", p.mean());
}

/// Each method's reported objective recomputed from scratch on the direct
/// block-matrix path (method.md §8's reference) at the learned lambda,
/// sigma_T and weights.
fn direct_objective(
    sources: &[travd_engine::learning::search::SourceModel],
    target: &travd_engine::base::data::Dataset,
    result: &travd_engine::learning::search::LearningResult,
) -> f64 {
    use travd_engine::transfer::direct::log_densities_direct;
    use travd_engine::transfer::prior::TransferPrior;
    let mut per_point: Vec<Vec<f64>> = vec![Vec::new(); target.len()];
    // Components by source name: `marginal` gives several per source.
    for w in result.model.sources() {
        if w.weight <= 0.0 {
            continue;
        }
        let s = sources.iter().find(|s| *s.name == *w.source).unwrap();
        let prior = TransferPrior::new(s.model.clone(), target.x()).unwrap();
        let ld = log_densities_direct(&prior, target.y(), result.sigma_t, result.folds, w.lambda)
            .unwrap();
        for (j, v) in ld.iter().enumerate() {
            per_point[j].push(w.weight.ln() + v);
        }
    }
    per_point
        .iter()
        .map(|t| travd_engine::mixture::gaussian_mixture::log_sum_exp(t))
        .sum()
}

#[test]
fn every_method_reports_the_objective_it_reached_and_refined_beats_the_search() {
    use travd_engine::learning::calibrated::LearningMethod;
    let sources = vec![
        fitted_source("early", 60, 9.0, 11),
        fitted_source("near", 60, 13.0, 12),
        fitted_source("late", 60, 24.0, 13),
    ];
    let target = slip_domain(20, 0.0, 6.0, 12.5, 0.04, 14);
    let mut objectives = Vec::new();
    for method in LearningMethod::ALL {
        let options = LearningOptions {
            lambda_candidates: 40,
            sigma_grid: SigmaGrid::Auto { points: 5 },
            lambda_threshold: 0.3,
            method,
            ..Default::default()
        };
        let r = learn(&sources, &target, &options).unwrap();
        assert_eq!(r.method, method);
        let direct = direct_objective(&sources, &target, &r);
        assert!(
            (direct - r.objective).abs() <= 1e-8 * r.objective.abs().max(1.0),
            "{}: reported {} vs direct {direct}",
            method.name(),
            r.objective
        );
        let w: Vec<f64> = r.model.sources().iter().map(|s| s.weight).collect();
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{w:?}");
        for s in r.model.sources() {
            // marginal_open alone keeps weight below lam_th, at lam = 0.
            let guarded = method != LearningMethod::MarginalOpen;
            assert!(
                s.weight == 0.0 || s.lambda >= 0.3 || (!guarded && s.lambda == 0.0),
                "guard: {s:?}"
            );
            assert!((-1.0..=1.0).contains(&s.lambda));
        }
        let below = r.model.weight_below(0.3);
        match method {
            LearningMethod::MarginalOpen => assert!(below > 0.0 && below < 1.0, "{below}"),
            _ => assert_eq!(below, 0.0),
        }
        objectives.push(r.objective);
    }
    // Refined starts at the search's optimum and never goes below it.
    assert!(objectives[1] >= objectives[0], "{objectives:?}");
}

//! Known answers of the route evaluation (method.md §11).

use std::sync::Arc;

use faer::Mat;

use super::*;
use crate::base::data::Dataset;
use crate::base::rng::SeededRng;
use crate::gp::joint::JointGaussian;
use crate::gp::noise_growth::GrownNoiseWeight;
use crate::hyper::fit::fit_gpr;
use crate::hyper::options::FitOptions;
use crate::kernels::kernel::KernelKind;
use crate::mixture::mstgpr::MsTgpr;
use crate::mixture::risk::p_risk;
use crate::transfer::prior::TransferPrior;

fn settings(noise: Noise) -> RouteSettings {
    RouteSettings {
        speed_m_s: 0.1,
        y_threshold: 0.6,
        energy_budget_j: None,
        cvar_alpha: 0.9,
        samples: DEFAULT_SAMPLES,
        seed: 7,
        noise,
    }
}

fn climb(length_m: f64) -> Segment {
    Segment {
        length_m,
        descent: false,
        terrain: vec![(0, 1.0)],
    }
}

/// A slip model of the demo's shape: two fitted sources, a target with
/// gentle samples only, three components.
fn mission_model() -> MsTgpr {
    let mut rng = SeededRng::new(11);
    let mut data = |n: usize, hi: f64, mid: f64| {
        let rows: Vec<Vec<f64>> = (0..n).map(|_| vec![rng.uniform_in(0.0, hi)]).collect();
        let y: Vec<f64> = rows
            .iter()
            .map(|r| 1.0 / (1.0 + (-(r[0] - mid) / 3.0).exp()) + 0.05 * rng.normal())
            .collect();
        Dataset::new(&rows, &y).expect("valid")
    };
    let sources = [data(120, 28.0, 12.0), data(120, 28.0, 16.0)];
    let target = data(25, 6.0, 14.0);
    let priors: Vec<TransferPrior> = sources
        .into_iter()
        .map(|d| {
            let (model, _) =
                fit_gpr(d, KernelKind::SquaredExponential, &FitOptions::default()).expect("fits");
            TransferPrior::new(Arc::new(model), target.x()).expect("prior")
        })
        .collect();
    let mut all = priors.clone();
    all.push(priors[0].clone());
    MsTgpr::with_weights(
        &all,
        &["a".into(), "b".into(), "a".into()],
        &[0.9, 0.95, 0.0],
        &[0.5, 0.35, 0.15],
        0.05,
        target.y(),
    )
    .expect("model")
}

fn terrain_at(model: &MsTgpr, pitch: &[f64]) -> Terrain {
    let x = Mat::from_fn(pitch.len(), 1, |i, _| pitch[i]);
    Terrain {
        slip: model.predict_joint(x.as_ref()).expect("joint"),
        power: None,
    }
}

/// The mission model with sigma_T alone, and with even odds on grown
/// noise (§10.2).
fn plain_and_grown() -> (MsTgpr, MsTgpr) {
    let grown = mission_model()
        .with_grown_noise(GrownNoiseWeight::EVEN)
        .expect("grown");
    (mission_model(), grown)
}

/// The joint predictive's marginals are the point query's, component by
/// component: its diagonal is the §8 variance and its mean the §8 mean,
/// under one noise hypothesis or both (§10.2).
#[test]
fn the_joint_predictives_marginals_are_the_point_prediction() {
    let (plain, grown) = plain_and_grown();
    let pitch: Vec<f64> = (0..12).map(|i| -2.0 + 2.5 * i as f64).collect();
    let x = Mat::from_fn(pitch.len(), 1, |i, _| pitch[i]);
    for model in [&grown, &plain] {
        joint_marginals_are_point_predictions(model, x.as_ref());
    }
    let joint = plain.predict_joint(x.as_ref()).expect("joint");
    // Neighbouring slopes move together; the covariance is a covariance.
    let c = &joint.components[0].latent_covariance;
    let rho = c[(5, 6)] / (c[(5, 5)] * c[(6, 6)]).sqrt();
    assert!(
        rho > 0.5 && rho <= 1.0 + 1e-12,
        "correlation 2.5 deg apart: {rho}"
    );
}

fn joint_marginals_are_point_predictions(model: &MsTgpr, x: faer::MatRef<'_, f64>) {
    let joint = model.predict_joint(x).expect("joint");
    let point = model.predict(x).expect("point");
    for i in 0..x.nrows() {
        let want = point.observation(i);
        let latent = point.latent(i);
        let got = joint.marginal(i, true);
        assert_eq!(got.weights, want.weights);
        for c in 0..want.means.len() {
            assert!((got.means[c] - want.means[c]).abs() < 1e-10, "mean {i} {c}");
            assert!(
                (got.variances[c] - want.variances[c]).abs() < 1e-9,
                "variance {i} {c}"
            );
            let lv = joint.marginal(i, false).variances[c];
            assert!((lv - latent.variances[c]).abs() < 1e-9);
        }
    }
}

/// Even odds on grown noise (§10.2) give each component twice at half its
/// weight, the same mean and latent variance, the fitted noise then the
/// grown one: equal inside the target's inputs, apart beyond them.
#[test]
fn grown_noise_splits_each_component_into_its_two_noises() {
    let (plain, grown) = plain_and_grown();
    let x = Mat::from_fn(2, 1, |i, _| [3.0, 25.0][i]);
    let (p, g) = (
        plain.predict(x.as_ref()).expect("plain"),
        grown.predict(x.as_ref()).expect("grown"),
    );
    let k = p.at(0).weights.len();
    assert_eq!(g.components.len(), 2 * k);
    let target_noise = 0.05f64.powi(2);
    for i in 0..2 {
        let (a, b) = (p.at(i), g.at(i));
        for c in 0..k {
            assert_eq!(b.weights[2 * c], 0.5 * a.weights[c]);
            assert_eq!(b.weights[2 * c + 1], 0.5 * a.weights[c]);
            assert!(!g.components[2 * c].grown_noise && g.components[2 * c + 1].grown_noise);
            for twin in [2 * c, 2 * c + 1] {
                assert_eq!(b.means[twin], a.means[c]);
                assert_eq!(b.latent_variances[twin], a.latent_variances[c]);
            }
            assert_eq!(b.variances[2 * c], a.variances[c]);
            let (fitted, grown) = (
                a.variances[c] - a.latent_variances[c],
                b.variances[2 * c + 1] - b.latent_variances[2 * c + 1],
            );
            assert!((fitted - target_noise).abs() < 1e-12, "sigma_T^2: {fitted}");
            if i == 0 {
                // 3 degrees lies among the target's samples (0 to 6).
                assert!((grown - fitted).abs() < 1e-15, "{grown} vs {fitted}");
            } else {
                assert!(
                    (grown - fitted).abs() > 0.01 * fitted,
                    "{grown} vs {fitted}"
                );
            }
        }
    }
}

/// A one-segment route's risk is the point risk: exactly for the
/// segment's own figure, within four standard errors for the route's
/// Monte Carlo.
#[test]
fn a_one_segment_route_is_the_point_risk() {
    let model = mission_model();
    let x = Mat::from_fn(1, 1, |_, _| 16.0);
    let point = p_risk(
        &model.predict(x.as_ref()).expect("point").observation(0),
        0.6,
    );
    assert!(point > 0.2 && point < 0.8, "a risk worth testing: {point}");
    let route = evaluate(
        &[climb(5.0)],
        &[terrain_at(&model, &[16.0])],
        &settings(Noise::Observed),
    )
    .expect("route");
    assert!((route.segments[0].p_risk - point).abs() < 1e-12);
    let risk = 1.0 - route.p_safe.p;
    assert!(
        (risk - point).abs() < 4.0 * route.p_safe.standard_error,
        "{risk} vs {point}"
    );
    assert_eq!(route.riskiest_segment, Some(0));
}

/// Latent slip: n identical segments are one segment (perfect
/// correlation), draw for draw. Observed slip: the route risk lies between
/// that and independent segments.
#[test]
fn identical_segments_are_one_segment_latent_and_between_bounds_observed() {
    let model = mission_model();
    let one = evaluate(
        &[climb(5.0)],
        &[terrain_at(&model, &[13.0])],
        &settings(Noise::Latent),
    )
    .expect("one");
    let five = evaluate(
        &vec![climb(5.0); 5],
        &[terrain_at(&model, &[13.0; 5])],
        &settings(Noise::Latent),
    )
    .expect("five");
    assert_eq!(one.p_safe, five.p_safe);
    let exact = 1.0 - five.segments[0].p_risk;
    assert!((five.p_safe.p - exact).abs() < 4.0 * five.p_safe.standard_error);

    let observed = settings(Noise::Observed);
    let five = evaluate(
        &vec![climb(5.0); 5],
        &[terrain_at(&model, &[13.0; 5])],
        &observed,
    )
    .expect("five");
    let safe_one = 1.0 - five.segments[0].p_risk;
    let independent = safe_one.powi(5);
    let se = five.p_safe.standard_error;
    assert!(
        safe_one - independent > 0.1,
        "bounds far enough apart to test"
    );
    assert!(
        five.p_safe.p < safe_one - 4.0 * se,
        "noise makes segments differ"
    );
    assert!(
        five.p_safe.p > independent + 4.0 * se,
        "the latent slip still ties them"
    );
}

/// One Gaussian with an SE covariance (variance 0.01, lengthscale 2):
/// two segments d apart.
fn two_points(d: f64) -> Terrain {
    let k = |a: f64, b: f64| 0.01 * (-(a - b).powi(2) / 8.0).exp();
    let x = [0.0, d];
    let cov = Mat::from_fn(2, 2, |i, j| k(x[i], x[j]));
    Terrain {
        slip: JointMixture::single(JointGaussian::new(vec![0.55, 0.58], cov, vec![0.0; 2])),
        power: None,
    }
}

/// Segments far apart in feature space are independent: the route's safe
/// probability moves from the perfectly correlated value to the product
/// of the segments' as they separate.
#[test]
fn far_apart_segments_multiply() {
    let s = settings(Noise::Latent);
    let route = |d: f64| evaluate(&[climb(1.0), climb(1.0)], &[two_points(d)], &s).expect("route");
    let far = route(30.0);
    let product = (1.0 - far.segments[0].p_risk) * (1.0 - far.segments[1].p_risk);
    assert!((far.p_safe.p - product).abs() < 4.0 * far.p_safe.standard_error);
    let near = route(0.0);
    let tied = 1.0 - far.segments[0].p_risk.max(far.segments[1].p_risk);
    assert!((near.p_safe.p - tied).abs() < 4.0 * near.p_safe.standard_error);
    let mid = route(2.0);
    assert!(near.p_safe.p > mid.p_safe.p && mid.p_safe.p > far.p_safe.p);
}

/// At the default number of draws the worst case (p = 1/2) has a standard
/// error below 0.005, and the reported error is the binomial one.
#[test]
fn the_default_draws_give_a_standard_error_below_half_a_percent() {
    let g = JointGaussian::new(vec![0.6], Mat::from_fn(1, 1, |_, _| 0.04), vec![0.0]);
    let terrain = Terrain {
        slip: JointMixture::single(g),
        power: None,
    };
    let route = evaluate(&[climb(1.0)], &[terrain], &settings(Noise::Latent)).expect("route");
    let p = route.p_safe.p;
    assert!((p - 0.5).abs() < 0.02, "{p}");
    let n = DEFAULT_SAMPLES as f64;
    assert!((route.p_safe.standard_error - (p * (1.0 - p) / n).sqrt()).abs() < 1e-15);
    assert!(route.p_safe.standard_error < 0.005);
}

fn fixed(values: &[f64]) -> JointMixture {
    let n = values.len();
    JointMixture::single(JointGaussian::new(
        values.to_vec(),
        Mat::zeros(n, n),
        vec![0.0; n],
    ))
}

/// With a deterministic model, energy is power x time: a 10 m climb at
/// slip 0.2 and 30 W at 0.1 m/s takes 125 s and 3,750 J; a 10 m descent
/// is braked at the commanded speed, 100 s at its 20 W.
#[test]
fn energy_is_power_times_time_for_a_deterministic_model() {
    let terrain = Terrain {
        slip: fixed(&[0.2, 0.0]),
        power: Some(fixed(&[30.0, 20.0])),
    };
    let segments = [
        climb(10.0),
        Segment {
            descent: true,
            ..climb(10.0)
        },
    ];
    let mut s = settings(Noise::Observed);
    s.energy_budget_j = Some(5_000.0);
    let route = evaluate(&segments, &[terrain], &s).expect("route");
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9 * b.abs().max(1.0);
    let climb = &route.segments[0];
    assert!(close(climb.time_s.median, 125.0) && close(climb.time_s.upper, 125.0));
    assert!(close(climb.time_at_mean_slip_s, 125.0));
    let e = climb.energy_j.expect("energy");
    assert!(close(e.lower, 3_750.0) && close(e.median, 3_750.0) && close(e.upper, 3_750.0));
    let descent = &route.segments[1];
    assert!(descent.slip.is_none() && descent.p_risk == 0.0);
    assert!(close(descent.time_s.median, 100.0));
    assert!(close(descent.energy_j.expect("energy").median, 2_000.0));
    assert!(close(route.time_s.median, 225.0) && close(route.time_cvar_s, 225.0));
    assert!(close(route.energy_j.expect("energy").upper, 5_750.0));
    assert_eq!(route.p_over_budget.expect("budget").p, 1.0);
    assert_eq!(route.p_safe.p, 1.0);
}

/// Slip at or above 1: stuck, time and energy infinite.
#[test]
fn a_stuck_rover_takes_forever() {
    let terrain = Terrain {
        slip: fixed(&[1.05]),
        power: Some(fixed(&[40.0])),
    };
    let route = evaluate(&[climb(3.0)], &[terrain], &settings(Noise::Latent)).expect("route");
    assert_eq!(route.p_stuck.p, 1.0);
    assert_eq!(route.segments[0].p_stuck, 1.0);
    assert!(route.time_s.median.is_infinite() && route.time_cvar_s.is_infinite());
    assert!(route.energy_j.expect("energy").lower.is_infinite());
}

/// A segment on a classifier's mixture of terrains: its risk is the
/// mixture's, and two such segments draw their terrains independently.
#[test]
fn a_terrain_classifiers_probabilities_mix_the_terrains() {
    let terrains = [
        Terrain {
            slip: fixed(&[0.1, 0.1]),
            power: None,
        },
        Terrain {
            slip: fixed(&[0.7, 0.7]),
            power: None,
        },
    ];
    let mixed = Segment {
        length_m: 1.0,
        descent: false,
        terrain: vec![(0, 0.3), (1, 0.7)],
    };
    let route =
        evaluate(&[mixed.clone(), mixed], &terrains, &settings(Noise::Latent)).expect("route");
    assert!((route.segments[0].p_risk - 0.7).abs() < 1e-12);
    let se = route.p_safe.standard_error;
    assert!(
        (route.p_safe.p - 0.09).abs() < 4.0 * se,
        "{}",
        route.p_safe.p
    );
}

/// A segment that is sand (slip 0.5, 60 W) with probability 0.3 and
/// gravel (slip 0, 20 W) otherwise, 10 m at 0.1 m/s: 12,000 J on sand
/// (200 s), 2,000 J on gravel (100 s), nothing in between. Drawing slip
/// and power each from its own mixture would put 42% of the draws on
/// 4,000 and 6,000 J and the median at 4,000.
#[test]
fn a_segments_energy_keeps_slip_and_power_on_one_terrain() {
    let terrains = [
        Terrain {
            slip: fixed(&[0.5]),
            power: Some(fixed(&[60.0])),
        },
        Terrain {
            slip: fixed(&[0.0]),
            power: Some(fixed(&[20.0])),
        },
    ];
    let mixed = Segment {
        length_m: 10.0,
        descent: false,
        terrain: vec![(0, 0.3), (1, 0.7)],
    };
    let route = evaluate(&[mixed], &terrains, &settings(Noise::Latent)).expect("route");
    let segment = route.segments[0].energy_j.expect("energy");
    let whole = route.energy_j.expect("energy");
    for e in [segment, whole] {
        assert_eq!((e.lower, e.median, e.upper), (2_000.0, 2_000.0, 12_000.0));
    }
}

/// The same with spread on each terrain: the segment's energy interval is
/// the one-segment route's, to Monte Carlo error (different draws).
#[test]
fn a_segments_energy_interval_is_the_one_segment_routes() {
    let spread = |slip: (f64, f64), power: (f64, f64)| Terrain {
        slip: JointMixture::single(JointGaussian::new(
            vec![slip.0],
            Mat::from_fn(1, 1, |_, _| slip.1 * slip.1),
            vec![0.0],
        )),
        power: Some(JointMixture::single(JointGaussian::new(
            vec![power.0],
            Mat::from_fn(1, 1, |_, _| power.1 * power.1),
            vec![0.0],
        ))),
    };
    let terrains = [
        spread((0.45, 0.05), (60.0, 5.0)),
        spread((0.05, 0.02), (20.0, 2.0)),
    ];
    let mixed = Segment {
        length_m: 10.0,
        descent: false,
        terrain: vec![(0, 0.4), (1, 0.6)],
    };
    let route = evaluate(&[mixed], &terrains, &settings(Noise::Latent)).expect("route");
    let segment = route.segments[0].energy_j.expect("energy");
    let whole = route.energy_j.expect("energy");
    let near = |a: f64, b: f64| (a - b).abs() <= 0.03 * b;
    assert!(near(segment.lower, whole.lower), "{segment:?} vs {whole:?}");
    assert!(
        near(segment.median, whole.median),
        "{segment:?} vs {whole:?}"
    );
    assert!(near(segment.upper, whole.upper), "{segment:?} vs {whole:?}");
}

#[test]
fn bad_settings_are_refused() {
    let t = || Terrain {
        slip: fixed(&[0.1]),
        power: None,
    };
    let ok = settings(Noise::Latent);
    assert!(evaluate(&[], &[t()], &ok).is_err());
    assert!(evaluate(&[climb(0.0)], &[t()], &ok).is_err());
    assert!(
        evaluate(&[climb(1.0), climb(1.0)], &[t()], &ok).is_err(),
        "one point per segment"
    );
    for bad in [
        RouteSettings {
            speed_m_s: 0.0,
            ..ok
        },
        RouteSettings {
            cvar_alpha: 1.0,
            ..ok
        },
        RouteSettings { samples: 0, ..ok },
    ] {
        assert!(evaluate(&[climb(1.0)], &[t()], &bad).is_err());
    }
}

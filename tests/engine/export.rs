//! The model export carries enough to recompute every prediction.

use std::sync::Arc;

use faer::Mat;
use travd_engine::export::{ExportLabels, GpExport, ModelExport};
use travd_engine::learning::calibrated::LearningMethod;
use travd_engine::learning::search::{LearningOptions, learn};

use crate::helpers::{fitted_source, slip_domain};

#[test]
fn export_round_trips_through_json_to_identical_predictions() {
    for method in LearningMethod::ALL {
        export_round_trips_for(method);
    }
}

fn export_round_trips_for(method: LearningMethod) {
    let sources = vec![
        fitted_source("a", 60, 12.0, 1),
        fitted_source("b", 60, 18.0, 2),
        fitted_source("c", 60, 25.0, 3),
    ];
    let target = slip_domain(15, 0.0, 5.0, 14.0, 0.04, 4);
    let result = learn(
        &sources,
        &target,
        &LearningOptions {
            lambda_threshold: 0.3,
            method,
            ..Default::default()
        },
    )
    .unwrap();
    let labels = ExportLabels {
        index: "slip".into(),
        features: vec!["pitch_deg".into()],
        lambda_threshold: 0.3,
    };
    let pairs: Vec<(String, Arc<_>)> = sources
        .iter()
        .map(|s| (s.name.clone(), s.model.clone()))
        .collect();
    let export = ModelExport::from_learning(&result, &pairs, &target, &labels, true).unwrap();
    let json = serde_json::to_string(&export).unwrap();
    let back: ModelExport = serde_json::from_str(&json).unwrap();
    assert_eq!(back, export);
    assert_eq!(back.method, method.name());
    let rebuilt = back.to_model().unwrap();
    // The noise hypotheses (method.md §10.2) come back as learned.
    assert_eq!(rebuilt.grown_noise(), method.grown_noise_weight());
    if !method.grown_noise_weight().is_none() {
        // A record from before the field was exported is rebuilt as it was
        // learned then: the noise at its fitted level only.
        let mut old = serde_json::to_value(&export).unwrap();
        old.as_object_mut().unwrap().remove("grown_noise_weight");
        let old: ModelExport = serde_json::from_value(old).unwrap();
        let model = old.to_model().unwrap();
        assert!(model.grown_noise().is_none());
        let x = Mat::from_fn(1, 1, |_, _| 20.0);
        let (new, old) = (
            rebuilt.predict(x.as_ref()).unwrap(),
            model.predict(x.as_ref()).unwrap(),
        );
        assert_eq!(new.components.len(), 2 * old.components.len());
    }
    let x = Mat::from_fn(61, 1, |i, _| 0.5 * i as f64);
    let a = result.model.predict(x.as_ref()).unwrap();
    let b = rebuilt.predict(x.as_ref()).unwrap();
    assert_eq!(a.components.len(), b.components.len());
    assert_eq!(a.components, b.components);
    for i in 0..61 {
        let (pa, pb) = (a.at(i), b.at(i));
        for k in 0..a.components.len() {
            assert!((pa.means[k] - pb.means[k]).abs() <= 1e-12);
            assert!((pa.variances[k] - pb.variances[k]).abs() <= 1e-12);
        }
    }
    // Without data the export says why it cannot be rebuilt.
    let bare = ModelExport::from_learning(&result, &pairs, &target, &labels, false).unwrap();
    assert!(bare.to_model().is_err());
    let value: serde_json::Value = serde_json::to_value(&bare).unwrap();
    for key in [
        "index",
        "kernel",
        "features",
        "sigma_t",
        "lambda_threshold",
        "objective",
        "seed",
        "components",
        "n_target",
        "grown_noise_weight",
    ] {
        assert!(value.get(key).is_some(), "export lacks {key}");
    }
    let c = &value["components"][0];
    for key in [
        "source",
        "lambda",
        "weight",
        "normalization",
        "hyperparameters",
        "noise_variance",
    ] {
        assert!(c.get(key).is_some(), "component lacks {key}");
    }
    assert!(c["hyperparameters"].get("a1").is_some() && c["hyperparameters"]["a2"].is_array());
}

#[test]
fn reference_gp_export_rebuilds_the_same_predictions() {
    let source = fitted_source("a", 60, 12.0, 1);
    let export = GpExport::of(&source.model);
    let back: GpExport = serde_json::from_str(&serde_json::to_string(&export).unwrap()).unwrap();
    assert_eq!(back, export);
    let rebuilt = back.to_model().unwrap();
    assert_eq!(
        rebuilt.log_marginal_likelihood(),
        source.model.log_marginal_likelihood()
    );
    let x = Mat::from_fn(31, 1, |i, _| i as f64);
    let a = source.model.predict(x.as_ref()).unwrap();
    let b = rebuilt.predict(x.as_ref()).unwrap();
    assert_eq!(
        a, b,
        "same data and hyperparameters give bit-identical predictions"
    );
}

//! A whole mission over both transports: the library imported over REST
//! (CSV), the mission created and its samples streamed over gRPC, and every
//! answer equal to what the engine computes from the same data; then a
//! restart that answers with the same versions without retraining, and
//! queries answered by the old version while a new one trains.

use std::sync::Arc;

use serde_json::{Value, json};
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;
use travd::samples::csv::{parse_samples, write_samples};
use travd::samples::selection::{Selection, domain_data};
use travd::samples::{Feature, Index, Sample};
use travd_engine::base::data::points;
use travd_engine::hyper::options::FitOptions;
use travd_engine::kernels::kernel::KernelKind;
use travd_engine::learning::reference::ReferenceGpr;
use travd_engine::learning::search::{LearningOptions, SourceModel, learn};
use travd_engine::mixture::risk::p_risk;

use crate::helpers::{
    TestApp, assert_schema, fresh_dir, grpc_channel, openapi, sample_pb, spawn_app, wait_reference,
};

const SOURCES: [&str; 4] = ["compacted_sand", "small_rocks", "gravel", "bedrock"];
const TARGET: &str = "rough_sand";
const SEED: u64 = 5;

fn library() -> Vec<Sample> {
    parse_samples(travd::app::DEMO_LIBRARY).unwrap()
}

/// What the engine alone makes of the same data: reference GPRs with the
/// service's fit options (seed 0), then the §5 learning with the mission's.
fn engine_model(target: &[Sample], index: Index) -> travd_engine::mixture::mstgpr::MsTgpr {
    let all = library();
    let sources: Vec<SourceModel> = SOURCES
        .iter()
        .map(|name| {
            let d = domain_data(&all, name, index, &[Feature::PitchDeg], Selection::all()).unwrap();
            // What the service fits: travd's kernel for each index.
            let kind = index.default_kernel();
            let fit = FitOptions {
                seed: 0,
                ..FitOptions::default()
            };
            let r = ReferenceGpr::fit(name, &d.measured, &d.anchors, kind, &fit).unwrap();
            SourceModel {
                name: name.to_string(),
                model: Arc::new(r.model),
            }
        })
        .collect();
    let x: Vec<Vec<f64>> = target.iter().map(|s| vec![s.pitch_deg]).collect();
    let y: Vec<f64> = target.iter().map(|s| s.value(index).unwrap()).collect();
    let data = travd_engine::base::data::Dataset::new(&x, &y).unwrap();
    let options = LearningOptions {
        lambda_threshold: 0.8,
        seed: SEED,
        method: travd_engine::learning::calibrated::RECOMMENDED,
        ..LearningOptions::default()
    };
    learn(&sources, &data, &options).unwrap().model
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

async fn import_library(app: &TestApp) {
    let all = library();
    for name in SOURCES {
        let (anchors, measured): (Vec<Sample>, Vec<Sample>) = all
            .iter()
            .filter(|s| s.domain == name)
            .cloned()
            .partition(|s| s.anchor);
        let r = app
            .client
            .put(format!("{}/v1/domains/{name}", app.base))
            .json(&json!({"description": "imported", "anchors": anchors}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
        let (status, v) = app
            .post_csv(
                &format!("/v1/domains/{name}/samples"),
                &write_samples(&measured),
            )
            .await;
        assert_eq!(
            (status, v["accepted"].as_u64()),
            (200, Some(measured.len() as u64)),
            "{v}"
        );
    }
}

#[tokio::test]
async fn a_full_mission_answers_as_the_engine_does_and_survives_a_restart() {
    let doc = openapi();
    let dir = fresh_dir("full");
    let mut app = spawn_app(dir.clone(), false).await;
    import_library(&app).await;
    let (_, domains) = app.get("/v1/domains").await;
    for d in domains.as_array().unwrap() {
        assert_schema(&doc, "DomainSummary", d);
    }
    // Reference GPRs are fitted in the background, as the engine fits them.
    let all = library();
    let gravel = wait_reference(&app, "gravel", "slip").await;
    assert_schema(&doc, "ReferenceView", &gravel);
    // Power's kernel is the sum: its fields hold the parts' too, and the
    // document's oneOf must still name one family.
    let gravel_power = wait_reference(&app, "gravel", "power").await;
    let sum = &gravel_power["model"]["hyperparameters"];
    assert!(
        sum["a1"].is_number() && sum["a3"].is_number(),
        "{gravel_power}"
    );
    assert_schema(&doc, "ReferenceView", &gravel_power);
    let d = domain_data(
        &all,
        "gravel",
        Index::Slip,
        &[Feature::PitchDeg],
        Selection::all(),
    )
    .unwrap();
    let fit = FitOptions {
        seed: 0,
        ..FitOptions::default()
    };
    let engine_ref = ReferenceGpr::fit(
        "gravel",
        &d.measured,
        &d.anchors,
        KernelKind::SquaredExponential,
        &fit,
    )
    .unwrap();
    let lml = gravel["model"]["log_marginal_likelihood"].as_f64().unwrap();
    assert!(
        close(lml, engine_ref.model.log_marginal_likelihood()),
        "{lml}"
    );
    assert_eq!(
        gravel["model"]["n_training"].as_u64().unwrap() as usize,
        d.measured.len() + d.anchors.len()
    );
    // The dashboard's reference curve is that GP's predictive distribution.
    let (_, curve) = app
        .get("/v1/domains/gravel/curve?index=slip&from=0&to=30&step=2.5")
        .await;
    assert_schema(&doc, "ReferenceCurve", &curve);
    let grid: Vec<Vec<f64>> = (0..=12).map(|i| vec![2.5 * i as f64]).collect();
    let expected = engine_ref
        .model
        .predict(points(&grid).unwrap().as_ref())
        .unwrap();
    let drawn = curve["points"].as_array().unwrap();
    assert_eq!(drawn.len(), grid.len());
    for (i, p) in drawn.iter().enumerate() {
        assert_eq!(p["x"][0].as_f64().unwrap(), grid[i][0]);
        assert!(close(p["mean"].as_f64().unwrap(), expected.mean[i]), "{p}");
        assert!(
            close(p["sd"].as_f64().unwrap(), expected.variance[i].sqrt()),
            "{p}"
        );
    }
    let (status, problem) = app
        .get("/v1/domains/gravel/curve?index=slip&y_threshold=0.6")
        .await;
    assert_eq!(status, 400, "{problem}");
    let (status, _) = app.get("/v1/domains/no_such/curve").await;
    assert_eq!(status, 404);

    let mut missions = MissionsClient::new(grpc_channel(&app).await);
    let mission = missions
        .create_mission(pb::CreateMissionRequest {
            name: "rough sand climb".into(),
            sources: Some(pb::SourceList {
                names: SOURCES.iter().map(|s| s.to_string()).collect(),
            }),
            indices: vec![
                pb::IndexSettings {
                    index: "slip".into(),
                    lambda_threshold: Some(0.8),
                    learning: None,
                },
                pb::IndexSettings {
                    index: "power".into(),
                    lambda_threshold: None,
                    learning: None,
                },
            ],
            seed: SEED,
            features: Vec::new(),
        })
        .await
        .unwrap()
        .into_inner();
    let target: Vec<Sample> = all
        .iter()
        .filter(|s| s.domain == TARGET && !s.anchor && s.pitch_deg < 5.0)
        .cloned()
        .collect();
    let batches: Vec<pb::AppendSamplesRequest> = target
        .chunks(7)
        .map(|c| pb::AppendSamplesRequest {
            batch_id: String::new(),
            mission_id: mission.id.clone(),
            samples: c.iter().map(|s| sample_pb(s, "rover-1")).collect(),
        })
        .collect();
    let reply = missions
        .stream_samples(tokio_stream::iter(batches))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        (reply.accepted as usize, reply.total as usize),
        (target.len(), target.len())
    );
    let id = mission.id.clone();
    let slip = app.wait_trained_on(&id, "slip", target.len()).await;
    let power = app.wait_trained_on(&id, "power", target.len()).await;
    assert_schema(&doc, "ModelView", &slip);
    assert_eq!(slip["trained_on"].as_u64().unwrap() as usize, target.len());

    // Predictions and risk equal the engine's for the same data.
    let x: Vec<Vec<f64>> = (0..=12).map(|i| vec![2.5 * i as f64]).collect();
    let q = points(&x).unwrap();
    for (index, name) in [(Index::Slip, "slip"), (Index::Power, "power")] {
        let expected = engine_model(&target, index).predict(q.as_ref()).unwrap();
        let (status, p) = app
            .post(
                &format!("/v1/missions/{id}/predict"),
                &json!({"index": name, "x": x}),
            )
            .await;
        assert_eq!(status, 200, "{p}");
        assert_schema(&doc, "Prediction", &p);
        let grpc = missions
            .predict(pb::PredictRequest {
                mission_id: id.clone(),
                index: name.into(),
                x: x.iter().map(|r| pb::Point { x: r.clone() }).collect(),
                y_threshold: None,
                ..Default::default()
            })
            .await
            .unwrap()
            .into_inner();
        for (i, point) in p["points"].as_array().unwrap().iter().enumerate() {
            let obs = expected.observation(i);
            let (mean, var) = (
                point["mean"].as_f64().unwrap(),
                point["variance"].as_f64().unwrap(),
            );
            assert!(
                close(mean, obs.mean()),
                "{name} at {:?}: {mean} vs {}",
                x[i],
                obs.mean()
            );
            assert!(
                close(var, obs.variance()),
                "{name} at {:?}: {var} vs {}",
                x[i],
                obs.variance()
            );
            assert_eq!(grpc.points[i].mean, mean, "gRPC and REST answer alike");
            assert_eq!(grpc.points[i].variance, var);
        }
    }
    let slip_model = engine_model(&target, Index::Slip);
    let expected = slip_model.predict(q.as_ref()).unwrap();
    let (status, r) = app
        .post(
            &format!("/v1/missions/{id}/risk"),
            &json!({"index": "slip", "x": x, "y_threshold": 0.4, "p_threshold": 0.1}),
        )
        .await;
    assert_eq!(status, 200, "{r}");
    assert_schema(&doc, "RiskAnswer", &r);
    for (i, point) in r["points"].as_array().unwrap().iter().enumerate() {
        let p = p_risk(&expected.observation(i), 0.4);
        assert!(
            close(point["p_risk"].as_f64().unwrap(), p),
            "{point} vs {p}"
        );
        assert_eq!(point["label"], if p >= 0.1 { "high" } else { "low" });
    }
    let (status, curve) = app
        .get(&format!(
            "/v1/missions/{id}/curve?index=slip&from=0&to=30&step=2.5"
        ))
        .await;
    assert_eq!(status, 200, "{curve}");
    assert_schema(&doc, "Curve", &curve);
    assert_eq!(curve["points"].as_array().unwrap().len(), 13);
    assert!(close(
        curve["points"][12]["mean"].as_f64().unwrap(),
        expected.observation(12).mean()
    ));

    // A restart answers with the same versions, at once and without retraining.
    app.stop().await;
    let mut again = spawn_app(dir.clone(), false).await;
    for (name, before) in [("slip", &slip), ("power", &power)] {
        let (_, now) = again
            .get(&format!("/v1/missions/{id}/models/{name}?with_data=true"))
            .await;
        assert_eq!(now["status"], "ready", "{now}");
        for key in ["version", "trained_on", "trained_at", "history", "model"] {
            assert_eq!(now[key], before[key], "{name} {key} after restart");
        }
    }
    let (_, back) = again.get("/v1/domains/gravel/models/slip").await;
    assert_eq!(
        back["model"]["fitted_at"], gravel["model"]["fitted_at"],
        "not refitted"
    );

    let current = slip["version"].as_u64().unwrap();
    queries_are_answered_by_the_old_version_while_a_new_one_trains(&again, &id, current).await;
    again.stop().await;
}

/// Makes a source much larger so the retrain takes seconds, and queries
/// meanwhile: every answer comes at once from the current version until the
/// next is swapped in whole.
async fn queries_are_answered_by_the_old_version_while_a_new_one_trains(
    app: &TestApp,
    id: &str,
    current: u64,
) {
    let rows: Vec<Value> = (0..700)
        .map(|i| {
            let pitch = (i as f64 * 0.618_034).fract() * 25.0;
            let wobble = ((i * 7919) % 101) as f64 / 101.0 - 0.5;
            json!({"pitch_deg": pitch, "slip": 0.8 / (1.0 + (-(pitch - 15.0) / 3.0).exp()) + 0.04 * wobble})
        })
        .collect();
    let (status, _) = app
        .post("/v1/domains/gravel/samples", &json!({"samples": rows}))
        .await;
    assert_eq!(status, 200);
    let mut answered_while_training = 0;
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(300);
    loop {
        assert!(
            std::time::Instant::now() < deadline,
            "the next version never arrived"
        );
        let (_, before) = app.get(&format!("/v1/missions/{id}/models/slip")).await;
        let (status, p) = app
            .post(
                &format!("/v1/missions/{id}/predict"),
                &json!({"index": "slip", "x": [[12.0]]}),
            )
            .await;
        assert_eq!(status, 200, "a query never waits for training: {p}");
        let (_, after) = app.get(&format!("/v1/missions/{id}/models/slip")).await;
        if before["status"] == "training" && after["status"] == "training" {
            assert_eq!(
                p["model_version"], current,
                "the old version answers while training"
            );
            answered_while_training += 1;
        }
        if after["status"] == "ready" && after["version"] == current + 1 {
            break;
        }
        assert_ne!(after["status"], "failed", "{after}");
    }
    assert!(
        answered_while_training > 0,
        "the retrain was never observed"
    );
    let (_, p) = app
        .post(
            &format!("/v1/missions/{id}/predict"),
            &json!({"index": "slip", "x": [[12.0]]}),
        )
        .await;
    assert_eq!(p["model_version"], current + 1);
    let (_, model) = app.get(&format!("/v1/missions/{id}/models/slip")).await;
    let history: Vec<u64> = model["history"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| h["version"].as_u64().unwrap())
        .collect();
    assert_eq!(history, (1..=current + 1).collect::<Vec<_>>());
}

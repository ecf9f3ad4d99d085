//! A gRPC client reads every field of a model typed, without parsing JSON:
//! the typed fields equal the JSON export, which stays available opt-in.

use std::time::{Duration, Instant};

use serde_json::{Value, json};
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::domains_client::DomainsClient;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;

use crate::server::Server;
use crate::{grpc_channel, json_of};

fn close(a: f64, b: &Value) -> bool {
    let b = b.as_f64().unwrap();
    a == b || (a - b).abs() <= 1e-12 * b.abs().max(1.0)
}

fn assert_detail_is_export(detail: &pb::ModelDetail, export: &Value) {
    assert_eq!(detail.index, export["index"]);
    assert_eq!(detail.kernel, export["kernel"]);
    assert_eq!(json!(detail.features), export["features"]);
    assert_eq!(detail.method, export["method"]);
    assert!(close(detail.sigma_t, &export["sigma_t"]));
    assert!(close(detail.lambda_threshold, &export["lambda_threshold"]));
    assert!(close(detail.objective, &export["objective"]));
    assert_eq!(json!(detail.seed), export["seed"]);
    assert_eq!(
        json!(detail.lambda_candidates),
        export["search"]["lambda_candidates"]
    );
    assert_eq!(json!(detail.folds), export["search"]["folds"]);
    assert_eq!(json!(detail.sigma_grid), export["search"]["sigma_grid"]);
    assert_eq!(
        json!(detail.full_search_samples),
        export["search"]["full_search_samples"]
    );
    assert_eq!(json!(detail.n_target), export["n_target"]);
    assert!(close(
        detail.dissimilar_weight,
        &export["dissimilar_weight"]
    ));
    assert!(close(
        detail.grown_noise_weight,
        &export["grown_noise_weight"]
    ));
    let components = export["components"].as_array().unwrap();
    // The weight below lam_th is the components' own, summed.
    let below: f64 = components
        .iter()
        .filter(|c| c["lambda"].as_f64().unwrap() < detail.lambda_threshold)
        .map(|c| c["weight"].as_f64().unwrap())
        .sum();
    assert!((below - detail.dissimilar_weight).abs() <= 1e-12, "{below}");
    assert_eq!(detail.components.len(), components.len());
    for (typed, json) in detail.components.iter().zip(components) {
        assert_eq!(typed.source, json["source"]);
        assert!(close(typed.lambda, &json["lambda"]));
        assert!(close(typed.weight, &json["weight"]));
        assert!(close(
            typed.normalization_mean,
            &json["normalization"]["mean"]
        ));
        assert!(close(
            typed.normalization_std,
            &json["normalization"]["std"]
        ));
        assert!(close(typed.noise_variance, &json["noise_variance"]));
        // The noise growth (§10.2), absent from the JSON when there is none.
        let growth = json.get("noise_growth").cloned().unwrap_or(json!([]));
        assert_eq!(json!(typed.noise_growth), growth);
        let h = &json["hyperparameters"];
        match typed
            .hyperparameters
            .as_ref()
            .and_then(|h| h.kernel.as_ref())
            .unwrap()
        {
            pb::hyperparameters::Kernel::SquaredExponential(k) => {
                assert_eq!(detail.kernel, "squared_exponential");
                assert!(close(k.a1, &h["a1"]));
                assert_eq!(json!(k.a2), h["a2"]);
            }
            pb::hyperparameters::Kernel::Linear(k) => {
                assert_eq!(detail.kernel, "linear");
                assert!(close(k.a3, &h["a3"]) && close(k.a4, &h["a4"]));
            }
            pb::hyperparameters::Kernel::LinearSe(k) => {
                assert_eq!(detail.kernel, "linear_se");
                assert!(close(k.a3, &h["a3"]) && close(k.a4, &h["a4"]));
                assert!(close(k.a1, &h["a1"]));
                assert_eq!(json!(k.a2), h["a2"]);
            }
        }
    }
}

/// A prediction's components carry their lambda, its per-source summary
/// adds up the model's components, and `p_risk` is there for slip by
/// default but for power only at a threshold the client names (in W).
async fn predictions_name_lambdas_and_risk_only_with_a_threshold(
    server: &Server,
    http: &reqwest::Client,
    missions: &mut MissionsClient<tonic::transport::Channel>,
    id: &str,
    index: &str,
    detail: &pb::ModelDetail,
) {
    let predict = |threshold: Option<f64>| {
        let mut body = json!({"index": index, "x": [[4.0], [12.0]], "components": true});
        if let Some(t) = threshold {
            body["y_threshold"] = json!(t);
        }
        http.post(format!("{}/v1/missions/{id}/predict", server.base))
            .json(&body)
    };
    let rest: Value = json_of(predict(None)).await;
    let point = &rest["points"][0];
    let components = point["components"].as_array().unwrap();
    // The default method gives each component twice (method.md §10.2):
    // the noise at its fitted level, then grown, its weight split.
    let grown = detail.grown_noise_weight;
    assert_eq!(detail.method, "marginal_open");
    assert_eq!(grown, 0.5);
    assert_eq!(components.len(), 2 * detail.components.len());
    for (pair, typed) in components.chunks(2).zip(&detail.components) {
        for (c, (is_grown, share)) in pair.iter().zip([(false, 1.0 - grown), (true, grown)]) {
            assert_eq!(c["source"], typed.source.as_str());
            assert_eq!(c["grown_noise"], is_grown);
            assert!(close(typed.lambda, &c["lambda"]) && close(share * typed.weight, &c["weight"]));
        }
        assert_eq!(pair[0]["mean"], pair[1]["mean"]);
    }
    let sources = rest["sources"].as_array().unwrap();
    let total: f64 = sources.iter().map(|s| s["weight"].as_f64().unwrap()).sum();
    assert!((total - 1.0).abs() < 1e-9, "weights sum to 1: {total}");
    for s in sources {
        let mine: Vec<&pb::ModelComponent> = detail
            .components
            .iter()
            .filter(|c| c.source == s["source"])
            .collect();
        let weight: f64 = mine.iter().map(|c| c.weight).sum();
        assert_eq!(s["components"], json!(mine.len()));
        assert!(close(weight, &s["weight"]));
        if weight > 0.0 {
            let lambda = mine.iter().map(|c| c.weight * c.lambda).sum::<f64>() / weight;
            assert!((lambda - s["lambda"].as_f64().unwrap()).abs() < 1e-12);
        }
    }
    let grpc = missions
        .predict(pb::PredictRequest {
            mission_id: id.into(),
            index: index.into(),
            x: vec![pb::Point { x: vec![4.0] }, pb::Point { x: vec![12.0] }],
            y_threshold: None,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(grpc.sources.len(), sources.len());
    if index == "slip" {
        let p = point["p_risk"]
            .as_f64()
            .expect("slip has a default threshold");
        assert!((p - grpc.points[0].p_risk.unwrap()).abs() < 1e-12);
    } else {
        assert!(
            point.get("p_risk").is_none(),
            "no watts threshold given: {point}"
        );
        assert_eq!(grpc.points[0].p_risk, None);
        let at: Value = json_of(predict(Some(85.0))).await;
        let p = at["points"][1]["p_risk"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&p), "{p}");
        let curve: Value = json_of(http.get(format!(
            "{}/v1/missions/{id}/curve?index=power&from=0&to=10&step=5",
            server.base
        )))
        .await;
        assert!(curve.get("y_threshold").is_none() && curve["points"][0].get("p_risk").is_none());
    }
}

#[tokio::test]
async fn typed_model_fields_equal_the_json_export_for_both_indices() {
    travd::api::tls::install_default_provider();
    let mut server = Server::start_fresh("contract-model", &["--demo"]);
    let http = reqwest::Client::new();
    server.wait_up(&http).await;
    let mission: Value = json_of(
        http.post(format!("{}/v1/missions", server.base))
            .json(&json!({"name": "typed", "sources": ["compacted_sand", "gravel"], "seed": 3})),
    )
    .await;
    let id = mission["id"].as_str().unwrap().to_string();
    let samples: Vec<Value> = (0..10)
        .map(|i| {
            let pitch = f64::from(i) * 0.5;
            json!({"pitch_deg": pitch, "slip": 0.04 + 0.012 * pitch, "power_w": 80.0 + 2.0 * pitch})
        })
        .collect();
    let stored = http
        .post(format!("{}/v1/missions/{id}/samples", server.base))
        .json(&json!({ "samples": samples }))
        .send()
        .await
        .unwrap();
    assert_eq!(stored.status(), 200);
    let channel = grpc_channel(&server).await;
    let mut missions = MissionsClient::new(channel);
    for index in ["slip", "power"] {
        let request = |with_data| pb::ModelRequest {
            mission_id: id.clone(),
            index: index.into(),
            with_data,
        };
        let deadline = Instant::now() + Duration::from_secs(120);
        let model = loop {
            let m = missions
                .get_model(request(true))
                .await
                .unwrap()
                .into_inner();
            if m.status == "ready" {
                break m;
            }
            assert!(Instant::now() < deadline, "{index}: no model");
            tokio::time::sleep(Duration::from_millis(200)).await;
        };
        let detail = model.detail.as_ref().expect("typed detail");
        let export: Value = serde_json::from_slice(&model.export_json).unwrap();
        assert!(
            export["training_data"].is_object(),
            "with_data carries the training sets"
        );
        assert_detail_is_export(detail, &export);
        // The REST document agrees, and without with_data no JSON is sent.
        let rest: Value =
            json_of(http.get(format!("{}/v1/missions/{id}/models/{index}", server.base))).await;
        assert_eq!(rest["version"], json!(model.version));
        // Times: RFC 3339 in JSON, Unix seconds (named so) over gRPC.
        let when = travd::domain::SampleTime::from_unix(model.trained_at_unix_s);
        assert!(
            model.trained_at_unix_s > 1.7e9,
            "{}",
            model.trained_at_unix_s
        );
        assert_eq!(rest["trained_at"], when.as_str());
        assert!(when.as_str().ends_with('Z') && when.as_str().contains('T'));
        let last = model.history.last().unwrap();
        let listed = rest["history"].as_array().unwrap().last().unwrap();
        assert_eq!(
            listed["trained_at"],
            travd::domain::SampleTime::from_unix(last.trained_at_unix_s).as_str()
        );
        assert_detail_is_export(detail, &rest["model"]);
        let lean = missions
            .get_model(request(false))
            .await
            .unwrap()
            .into_inner();
        assert!(lean.export_json.is_empty());
        assert_eq!(lean.detail.as_ref(), Some(detail));
        assert_eq!(model.history.last().map(|h| h.version), Some(model.version));
        predictions_name_lambdas_and_risk_only_with_a_threshold(
            &server,
            &http,
            &mut missions,
            &id,
            index,
            detail,
        )
        .await;
        eprintln!(
            "{index}: {} typed components, method {}, sigma_T {}",
            detail.components.len(),
            detail.method,
            detail.sigma_t
        );
    }
    // A reference GPR's hyperparameters are typed too, equal to REST's.
    let mut domains = DomainsClient::new(grpc_channel(&server).await);
    for (name, index) in [("gravel", "slip"), ("gravel", "power")] {
        let typed = domains
            .get_reference_model(pb::ReferenceModelRequest {
                name: name.into(),
                index: index.into(),
            })
            .await
            .unwrap()
            .into_inner();
        let rest =
            json_of(http.get(format!("{}/v1/domains/{name}/models/{index}", server.base))).await;
        let h = &rest["model"]["hyperparameters"];
        match typed
            .hyperparameters
            .and_then(|h| h.kernel)
            .expect("typed hyperparameters")
        {
            pb::hyperparameters::Kernel::SquaredExponential(k) => {
                assert!(close(k.a1, &h["a1"]) && json!(k.a2) == h["a2"], "{h}");
            }
            pb::hyperparameters::Kernel::Linear(k) => {
                assert!(close(k.a3, &h["a3"]) && close(k.a4, &h["a4"]), "{h}");
            }
            pb::hyperparameters::Kernel::LinearSe(k) => {
                assert!(close(k.a3, &h["a3"]) && close(k.a4, &h["a4"]), "{h}");
                assert!(close(k.a1, &h["a1"]) && json!(k.a2) == h["a2"], "{h}");
            }
        }
        assert!(close(
            typed.noise_variance,
            &rest["model"]["noise_variance"]
        ));
    }
    server.terminate(Duration::from_secs(15));
}

//! Strict intake against the real binary: every bad batch is refused over
//! REST and gRPC with the field at fault, and nothing of it is stored.

use serde_json::{Value, json};
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::domains_client::DomainsClient;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;

use crate::server::Server;
use crate::{grpc_channel, json_of};

/// A gRPC sample at `pitch_deg` with slip 0.1, changed by `edit`.
fn pb_sample(edit: impl FnOnce(&mut pb::Sample)) -> pb::Sample {
    let mut s = pb::Sample {
        pitch_deg: 4.0,
        slip: Some(0.1),
        ..Default::default()
    };
    edit(&mut s);
    s
}

/// How many samples the domain `gravel` holds.
async fn stored(http: &reqwest::Client, base: &str) -> Option<usize> {
    let v = json_of(http.get(format!("{base}/v1/domains/gravel/samples"))).await;
    v["samples"].as_array().map(Vec::len)
}

#[tokio::test]
async fn bad_batches_are_refused_naming_the_field_and_store_nothing() {
    travd::api::tls::install_default_provider();
    let http = reqwest::Client::new();
    let mut server = Server::start_fresh("contract-intake", &[]);
    server.wait_up(&http).await;
    let base = server.base.clone();
    let put = http
        .put(format!("{base}/v1/domains/gravel"))
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(put.status(), 200);

    // (what, content type, body, status, field or detail it names)
    let csv = "text/csv";
    let js = "application/json";
    let cases: Vec<(&str, &str, String, u16, &str)> = vec![
        (
            "misspelt power column",
            csv,
            "pitch_deg,slip,powr_w\n4,0.1,20\n".into(),
            400,
            "did you mean `power_w`?",
        ),
        (
            "misspelt time column",
            csv,
            "pitch_deg,slip,tme\n4,0.1,5\n".into(),
            400,
            "did you mean `time`?",
        ),
        (
            "column named twice",
            csv,
            "pitch_deg,slip,slip\n4,0.1,0.2\n".into(),
            400,
            "appears twice",
        ),
        (
            "slip above its range (CSV)",
            csv,
            "pitch_deg,slip\n4,1.7\n".into(),
            400,
            "slip: 1.7 is outside [-1, 1.5]",
        ),
        (
            "unknown JSON field",
            js,
            json!({"samples": [{"pitch_deg": 4, "slipp": 0.1}]}).to_string(),
            400,
            "slipp",
        ),
        (
            "slip below its range",
            js,
            json!({"samples": [{"pitch_deg": 4, "slip": -2}]}).to_string(),
            400,
            "samples[0].slip",
        ),
        (
            "roll beyond 90",
            js,
            json!({"samples": [{"pitch_deg": 4, "slip": 0.1, "roll_deg": 95}]}).to_string(),
            400,
            "samples[0].roll_deg",
        ),
        (
            "negative roughness",
            js,
            json!({"samples": [{"pitch_deg": 4, "slip": 0.1, "roughness_m": -0.1}]}).to_string(),
            400,
            "samples[0].roughness_m",
        ),
        (
            "power of a megawatt and more",
            js,
            json!({"samples": [{"pitch_deg": 4, "power_w": 2e6}]}).to_string(),
            400,
            "samples[0].power_w",
        ),
        (
            "pitch beyond 90",
            js,
            json!({"samples": [{"pitch_deg": 95, "slip": 0.1}]}).to_string(),
            400,
            "samples[0].pitch_deg",
        ),
    ];
    for (what, content_type, body, status, names) in cases {
        let reply = http
            .post(format!("{base}/v1/domains/gravel/samples"))
            .header("content-type", content_type)
            .body(body)
            .send()
            .await
            .unwrap();
        assert_eq!(reply.status().as_u16(), status, "{what}");
        let problem: Value = reply.json().await.unwrap();
        let said = format!("{} {}", problem["field"], problem["detail"]);
        assert!(said.contains(names), "{what}: {problem}");
        assert_eq!(
            stored(&http, &base).await,
            Some(0),
            "{what}: nothing stored"
        );
    }

    // A misspelt domain is not found, never a new domain.
    let reply = http
        .post(format!("{base}/v1/domains/gravel3/samples"))
        .json(&json!({"samples": [{"pitch_deg": 4, "slip": 0.1}]}))
        .send()
        .await
        .unwrap();
    assert_eq!(reply.status(), 404);
    let domains = json_of(http.get(format!("{base}/v1/domains"))).await;
    assert_eq!(domains.as_array().map(Vec::len), Some(1), "{domains}");

    // An unknown source names its place in the list.
    let reply = http
        .post(format!("{base}/v1/missions"))
        .json(&json!({"name": "m", "sources": ["gravel", "basalt"]}))
        .send()
        .await
        .unwrap();
    assert_eq!(reply.status(), 404);
    let problem: Value = reply.json().await.unwrap();
    assert_eq!(problem["field"], "sources[1]", "{problem}");

    // The same refusals over gRPC.
    let channel = grpc_channel(&server).await;
    let mut domains = DomainsClient::new(channel.clone());
    let grpc_cases: Vec<(&str, pb::Sample, &str)> = vec![
        (
            "slip above its range",
            pb_sample(|s| s.slip = Some(1.7)),
            "samples[0].slip",
        ),
        (
            "roll beyond 90",
            pb_sample(|s| s.roll_deg = Some(-95.0)),
            "samples[0].roll_deg",
        ),
        (
            "negative roughness",
            pb_sample(|s| s.roughness_m = Some(-0.1)),
            "samples[0].roughness_m",
        ),
        (
            "power of a megawatt and more",
            pb_sample(|s| s.power_w = Some(2e6)),
            "samples[0].power_w",
        ),
    ];
    for (what, sample, names) in grpc_cases {
        let refused = domains
            .append_domain_samples(pb::AppendDomainSamplesRequest {
                name: "gravel".into(),
                samples: vec![sample],
                batch_id: String::new(),
            })
            .await
            .unwrap_err();
        assert_eq!(refused.code(), tonic::Code::InvalidArgument, "{what}");
        assert!(
            refused.message().contains(names),
            "{what}: {}",
            refused.message()
        );
        assert_eq!(
            stored(&http, &base).await,
            Some(0),
            "{what}: nothing stored"
        );
    }
    let refused = domains
        .append_domain_samples(pb::AppendDomainSamplesRequest {
            name: "gravel3".into(),
            samples: vec![pb_sample(|_| {})],
            batch_id: String::new(),
        })
        .await
        .unwrap_err();
    assert_eq!(refused.code(), tonic::Code::NotFound);
    refused_over_grpc(
        channel,
        &["gravel", "basalt"],
        tonic::Code::NotFound,
        "sources[1]",
    )
    .await;
}

/// Creating a mission on `sources` over gRPC is refused with `code`, its
/// message naming `field`.
async fn refused_over_grpc(
    channel: tonic::transport::Channel,
    sources: &[&str],
    code: tonic::Code,
    field: &str,
) {
    let refused = MissionsClient::new(channel)
        .create_mission(pb::CreateMissionRequest {
            name: "m".into(),
            sources: Some(pb::SourceList {
                names: sources.iter().map(|s| s.to_string()).collect(),
            }),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(refused.code(), code, "{}", refused.message());
    assert!(refused.message().contains(field), "{}", refused.message());
}

#[tokio::test]
async fn a_default_source_without_samples_is_left_out_and_a_named_one_refused() {
    travd::api::tls::install_default_provider();
    let http = reqwest::Client::new();
    let mut server = Server::start_fresh("contract-intake-empty", &["--demo"]);
    server.wait_up(&http).await;
    let base = server.base.clone();
    let put = http
        .put(format!("{base}/v1/domains/basalt3"))
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(put.status(), 200);

    // Named, the empty domain is refused by its place in the list.
    let reply = http
        .post(format!("{base}/v1/missions"))
        .json(&json!({"name": "named", "sources": ["gravel", "basalt3"]}))
        .send()
        .await
        .unwrap();
    assert_eq!(reply.status(), 409);
    let problem: Value = reply.json().await.unwrap();
    assert_eq!(problem["field"], "sources[1]", "{problem}");
    refused_over_grpc(
        grpc_channel(&server).await,
        &["gravel", "basalt3"],
        tonic::Code::FailedPrecondition,
        "sources[1]",
    )
    .await;
    let missions = json_of(http.get(format!("{base}/v1/missions"))).await;
    assert_eq!(missions.as_array().map(Vec::len), Some(0), "{missions}");

    // By default every domain is a source; the empty one is left out.
    let mission = json_of(
        http.post(format!("{base}/v1/missions"))
            .json(&json!({"name": "default", "indices": {"slip": {}}, "seed": 1})),
    )
    .await;
    assert_eq!(mission["default_sources"], true, "{mission}");
    assert!(
        mission["sources"]
            .as_array()
            .unwrap()
            .contains(&json!("basalt3")),
        "{mission}"
    );
    let id = mission["id"].as_str().unwrap();
    let samples: Vec<Value> = (0..10)
        .map(|i| json!({"pitch_deg": f64::from(i) * 0.5, "slip": 0.05 + 0.01 * f64::from(i)}))
        .collect();
    let posted = http
        .post(format!("{base}/v1/missions/{id}/samples"))
        .json(&json!({"samples": samples}))
        .send()
        .await
        .unwrap();
    assert_eq!(posted.status(), 200);
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(240);
    let model = loop {
        let model = json_of(http.get(format!("{base}/v1/missions/{id}/models/slip"))).await;
        if model["status"] == "ready" {
            break model;
        }
        assert!(model["status"] != "failed", "{model}");
        assert!(
            std::time::Instant::now() < deadline,
            "never trained: {model}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    };
    assert_eq!(model["left_out"], json!(["basalt3"]), "{model}");
    let used: Vec<&str> = model["model"]["components"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["source"].as_str().unwrap())
        .collect();
    assert!(!used.is_empty() && !used.contains(&"basalt3"), "{used:?}");
}

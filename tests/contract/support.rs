//! Every answer says where it stands (method.md §12), against the real
//! binary on the demo library: a mission on rough sand trained below 5
//! degrees from sources driven to about 30 is supported at 18 degrees and
//! extrapolated at 60, over REST and gRPC, flagged, listed, warned of, and
//! refused when the client asks.

use serde_json::{Value, json};
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;

use crate::server::Server;
use crate::{grpc_channel, json_of};

/// The demo library's gentle rough-sand samples (below 5 degrees, no
/// anchors), as the README's tour takes them.
fn gentle_rough_sand() -> String {
    let csv = include_str!("../../data/demo/surfaces.csv");
    let mut lines = csv.lines();
    let mut out = format!("{}\n", lines.next().unwrap());
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        if cells[0] == "rough_sand" && cells[6] == "0" && cells[1].parse::<f64>().unwrap() < 5.0 {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// Waits until the mission's slip model is ready (at most 300 s).
async fn slip_ready(http: &reqwest::Client, base: &str, id: &str) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(300);
    loop {
        let v = json_of(http.get(format!("{base}/v1/missions/{id}/models/slip"))).await;
        match v["status"].as_str() {
            Some("ready") => return,
            Some("failed") | Some("insufficient_data") => panic!("no model: {v}"),
            _ => {}
        }
        assert!(std::time::Instant::now() < deadline, "never ready: {v}");
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_point_beyond_every_source_is_flagged_listed_warned_of_and_refused_on_request() {
    travd::api::tls::install_default_provider();
    let http = reqwest::Client::new();
    let mut server = Server::start_fresh("contract-support", &["--demo"]);
    server.wait_up(&http).await;
    let base = server.base.clone();
    let mission = json_of(http.post(format!("{base}/v1/missions")).json(&json!({
        "name": "support",
        "sources": ["compacted_sand", "small_rocks", "gravel", "bedrock"],
        "indices": {"slip": {}},
        "seed": 1
    })))
    .await;
    let id = mission["id"].as_str().unwrap().to_string();
    let posted = http
        .post(format!("{base}/v1/missions/{id}/samples"))
        .header("content-type", "text/csv")
        .body(gentle_rough_sand())
        .send()
        .await
        .unwrap();
    assert!(posted.status().is_success(), "{}", posted.status());
    slip_ready(&http, &base, &id).await;

    // REST: 3 degrees lies among the target's samples, 18 among the
    // sources', 60 beyond everything.
    let reply = http
        .post(format!("{base}/v1/missions/{id}/predict"))
        .json(&json!({"index": "slip", "x": [[3.0], [18.0], [60.0]]}))
        .send()
        .await
        .unwrap();
    assert_eq!(reply.status(), 200);
    let warning = reply
        .headers()
        .get("warning")
        .map(|v| v.to_str().unwrap().to_string())
        .expect("a Warning header");
    assert!(
        warning.starts_with("299 travd \"extrapolated: points 2 "),
        "{warning}"
    );
    let p: Value = reply.json().await.unwrap();
    let support = |i: usize| p["points"][i]["support"].clone();
    assert_eq!(support(0)["in_target_box"], true, "{p}");
    assert_eq!(support(0)["extrapolated"], false);
    assert_eq!(support(1)["in_target_box"], false);
    assert_eq!(support(1)["extrapolated"], false);
    let at_18 = support(1)["supported_weight"].as_f64().unwrap();
    assert!(at_18 > 0.0 && at_18 <= 1.0, "{}", support(1));
    assert_eq!(support(2)["extrapolated"], true);
    assert_eq!(support(2)["in_target_box"], false);
    assert_eq!(support(2)["supported_weight"], 0.0);
    assert_eq!(p["extrapolated"], json!([2]));

    // Inside the data nothing is warned of.
    let inside = http
        .post(format!("{base}/v1/missions/{id}/predict"))
        .json(&json!({"index": "slip", "x": [[18.0]], "on_extrapolation": "refuse"}))
        .send()
        .await
        .unwrap();
    assert_eq!(inside.status(), 200);
    assert!(inside.headers().get("warning").is_none());

    let bad = http
        .post(format!("{base}/v1/missions/{id}/predict"))
        .json(&json!({"index": "slip", "x": [[18.0]], "on_extrapolation": "ignore"}))
        .send()
        .await
        .unwrap();
    assert_eq!(bad.status(), 400);

    // Risk and curve carry the same support.
    let risk = json_of(
        http.post(format!("{base}/v1/missions/{id}/risk"))
            .json(&json!({
                "index": "slip", "x": [[18.0], [60.0]], "y_threshold": 0.6, "p_threshold": 0.1
            })),
    )
    .await;
    assert_eq!(risk["points"][1]["support"]["extrapolated"], true, "{risk}");
    assert_eq!(risk["extrapolated"], json!([1]));
    let curve = json_of(http.get(format!(
        "{base}/v1/missions/{id}/curve?index=slip&from=0&to=60&step=10"
    )))
    .await;
    let flagged: Vec<bool> = curve["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["support"]["extrapolated"].as_bool().unwrap())
        .collect();
    // 0 to 30 lie in the sources' data, 40 and up beyond it.
    assert_eq!(
        flagged,
        [false, false, false, false, true, true, true],
        "{curve}"
    );
    assert_eq!(curve["extrapolated"], json!([4, 5, 6]));

    // A route lists its extrapolated segments.
    let route = http
        .post(format!("{base}/v1/missions/{id}/route"))
        .json(&json!({"speed_m_s": 0.05, "segments": [
            {"length_m": 10, "pitch_deg": 10}, {"length_m": 10, "pitch_deg": 45},
            {"length_m": 10, "pitch_deg": 12}, {"length_m": 10, "pitch_deg": -50}]}))
        .send()
        .await
        .unwrap();
    assert_eq!(route.status(), 200);
    assert!(route.headers().get("warning").is_some());
    let route: Value = route.json().await.unwrap();
    assert_eq!(route["extrapolated_segments"], json!([1]), "{route}");
    assert_eq!(route["segments"][1]["support"]["extrapolated"], true);
    assert_eq!(route["segments"][0]["support"]["extrapolated"], false);
    // A descent without a power model predicts nothing: no support.
    assert!(route["segments"][3]["support"].is_null(), "{route}");

    // Refused when asked, naming the point over predict and risk, the
    // segment over a route, alone or in a comparison.
    let steep = json!({"speed_m_s": 0.05, "on_extrapolation": "refuse", "segments": [
        {"length_m": 10, "pitch_deg": 10}, {"length_m": 10, "pitch_deg": 45}]});
    for (path, body, field) in [
        (
            "predict",
            json!({"index": "slip", "x": [[18.0], [60.0]], "on_extrapolation": "refuse"}),
            "x[1]",
        ),
        (
            "risk",
            json!({"index": "slip", "x": [[18.0], [60.0]], "y_threshold": 0.6,
                   "p_threshold": 0.1, "on_extrapolation": "refuse"}),
            "x[1]",
        ),
        ("route", steep.clone(), "segments[1]"),
        (
            "routes:compare",
            json!({"routes": [steep.clone()]}),
            "routes[0].segments[1]",
        ),
    ] {
        let r = http
            .post(format!("{base}/v1/missions/{id}/{path}"))
            .json(&body)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 422, "{path}");
        let problem: Value = r.json().await.unwrap();
        assert_eq!(problem["field"], field, "{path}: {problem}");
    }
    let gentle = json!({"speed_m_s": 0.05, "on_extrapolation": "refuse",
                        "segments": [{"length_m": 10, "pitch_deg": 10}]});
    let r = http
        .post(format!("{base}/v1/missions/{id}/route"))
        .json(&gentle)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200, "a supported route is answered");

    // gRPC: the same flags, the list, the metadata, and OUT_OF_RANGE.
    let mut grpc = MissionsClient::new(grpc_channel(&server).await);
    let point = |x: f64| pb::Point { x: vec![x] };
    let reply = grpc
        .predict(pb::PredictRequest {
            mission_id: id.clone(),
            index: "slip".into(),
            x: vec![point(18.0), point(60.0)],
            ..Default::default()
        })
        .await
        .unwrap();
    assert_eq!(
        reply
            .metadata()
            .get("travd-extrapolated")
            .unwrap()
            .to_str()
            .unwrap(),
        "1"
    );
    let reply = reply.into_inner();
    assert_eq!(reply.extrapolated, [1]);
    let s = reply.points[1].support.unwrap();
    assert!(s.extrapolated && !s.in_target_box && s.supported_weight == 0.0);
    let s = reply.points[0].support.unwrap();
    assert!(!s.extrapolated && (s.supported_weight - at_18).abs() < 1e-12);
    let refused = grpc
        .predict(pb::PredictRequest {
            mission_id: id.clone(),
            index: "slip".into(),
            x: vec![point(18.0), point(60.0)],
            on_extrapolation: "refuse".into(),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(refused.code(), tonic::Code::OutOfRange, "{refused}");
    assert!(refused.message().contains("x[1]"), "{refused}");
    let refused = grpc
        .evaluate_route(pb::RouteRequest {
            mission_id: id.clone(),
            route: Some(pb::RouteSpec {
                segments: vec![pb::RouteSegment {
                    length_m: 10.0,
                    pitch_deg: 45.0,
                    ..Default::default()
                }],
                speed_m_s: 0.05,
                on_extrapolation: Some("refuse".into()),
                ..Default::default()
            }),
        })
        .await
        .unwrap_err();
    assert_eq!(refused.code(), tonic::Code::OutOfRange, "{refused}");
    assert!(refused.message().contains("segment 0"), "{refused}");
}

//! The same invalid values over REST and gRPC: both refuse them naming the
//! same field (400 / INVALID_ARGUMENT), nothing is stored, and the store
//! still opens afterwards.

use serde_json::{Value, json};
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::domains_client::DomainsClient;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;

use crate::helpers::{TestApp, fresh_dir, grpc_channel, raw_http, spawn_app};

/// One invalid request, as each transport can carry it.
struct Row {
    what: &'static str,
    field: &'static str,
    /// Method, path and JSON body; `None` where JSON cannot carry the
    /// value (non-finite numbers).
    rest: Option<(&'static str, String, Value)>,
    /// `None` where protobuf cannot carry it (a misspelt field name).
    grpc: Option<GrpcCall>,
}

enum GrpcCall {
    Create(pb::CreateMissionRequest),
    PutDomain(pb::PutDomainRequest),
    Append(pb::AppendSamplesRequest),
}

fn index(name: &str, lambda: Option<f64>, learning: Option<&str>) -> pb::IndexSettings {
    pb::IndexSettings {
        index: name.into(),
        lambda_threshold: lambda,
        learning: learning.map(String::from),
    }
}

fn create(indices: Vec<pb::IndexSettings>, sources: Option<Vec<&str>>) -> GrpcCall {
    GrpcCall::Create(pb::CreateMissionRequest {
        name: "probe".into(),
        indices,
        sources: sources.map(|names| pb::SourceList {
            names: names.into_iter().map(String::from).collect(),
        }),
        seed: 0,
        features: Vec::new(),
    })
}

fn rest_create(body: Value) -> Option<(&'static str, String, Value)> {
    Some(("POST", "/v1/missions".into(), body))
}

fn timed_sample(time: &str) -> pb::Sample {
    pb::Sample {
        pitch_deg: 3.0,
        slip: Some(0.1),
        time: time.into(),
        ..Default::default()
    }
}

fn rows(mission: &str) -> Vec<Row> {
    let threshold = "indices.slip.lambda_threshold";
    let mut rows = vec![
        Row {
            what: "lambda_threshold below -1",
            field: threshold,
            rest: rest_create(
                json!({"name": "probe", "indices": {"slip": {"lambda_threshold": -5}}}),
            ),
            grpc: Some(create(vec![index("slip", Some(-5.0), None)], None)),
        },
        Row {
            what: "lambda_threshold above 1",
            field: threshold,
            rest: rest_create(
                json!({"name": "probe", "indices": {"slip": {"lambda_threshold": 1.5}}}),
            ),
            grpc: Some(create(vec![index("slip", Some(1.5), None)], None)),
        },
        Row {
            what: "lambda_threshold -Infinity",
            field: threshold,
            rest: None,
            grpc: Some(create(
                vec![index("slip", Some(f64::NEG_INFINITY), None)],
                None,
            )),
        },
        Row {
            what: "lambda_threshold NaN",
            field: threshold,
            rest: None,
            grpc: Some(create(vec![index("slip", Some(f64::NAN), None)], None)),
        },
        Row {
            what: "empty sources",
            field: "sources",
            rest: rest_create(json!({"name": "probe", "sources": []})),
            grpc: Some(create(vec![], Some(vec![]))),
        },
        Row {
            what: "duplicate sources",
            field: "sources[1]",
            rest: rest_create(json!({"name": "probe", "sources": ["gravel", "gravel"]})),
            grpc: Some(create(vec![], Some(vec!["gravel", "gravel"]))),
        },
        Row {
            what: "an unknown index",
            field: "indices.slop",
            rest: rest_create(json!({"name": "probe", "indices": {"slop": {}}})),
            grpc: Some(create(vec![index("slop", None, None)], None)),
        },
        Row {
            what: "an unknown learning method",
            field: "indices.slip.learning",
            rest: rest_create(json!({"name": "probe", "indices": {"slip": {"learning": "bayes"}}})),
            grpc: Some(create(vec![index("slip", None, Some("bayes"))], None)),
        },
        Row {
            what: "a blank mission name",
            field: "name",
            rest: rest_create(json!({"name": "  "})),
            grpc: Some(GrpcCall::Create(pb::CreateMissionRequest {
                name: "  ".into(),
                ..Default::default()
            })),
        },
        Row {
            what: "a misspelt field",
            field: "lambda_treshold",
            rest: rest_create(
                json!({"name": "probe", "indices": {"slip": {"lambda_treshold": 0.3}}}),
            ),
            grpc: None,
        },
        Row {
            what: "a misspelt sample field",
            field: "slipp",
            rest: Some((
                "POST",
                format!("/v1/missions/{mission}/samples"),
                json!({"samples": [{"pitch_deg": 3.0, "slipp": 0.1}]}),
            )),
            grpc: None,
        },
    ];
    for (what, bad, encoded) in [
        ("the domain name .", ".", "%2E"),
        ("the domain name ..", "..", "%2E%2E"),
    ] {
        rows.push(Row {
            what,
            field: "name",
            rest: Some(("PUT", format!("/v1/domains/{encoded}"), json!({}))),
            grpc: Some(GrpcCall::PutDomain(pb::PutDomainRequest {
                name: bad.into(),
                ..Default::default()
            })),
        });
        rows.push(Row {
            what,
            field: "sources[0]",
            rest: rest_create(json!({"name": "probe", "sources": [bad]})),
            grpc: Some(create(vec![], Some(vec![bad]))),
        });
    }
    for time in ["noon", "2026-02-30T00:00:00Z", "2026-12-16T05:57:22"] {
        rows.push(Row {
            what: "a sample time that is neither RFC 3339 nor Unix seconds",
            field: "samples[0].time",
            rest: Some((
                "POST",
                format!("/v1/missions/{mission}/samples"),
                json!({"samples": [{"pitch_deg": 3.0, "slip": 0.1, "time": time}]}),
            )),
            grpc: Some(GrpcCall::Append(pb::AppendSamplesRequest {
                batch_id: String::new(),
                mission_id: mission.into(),
                samples: vec![timed_sample(time)],
            })),
        });
    }
    rows
}

async fn send_rest(app: &TestApp, method: &str, path: &str, body: &Value) -> (u16, Value) {
    if path.contains("%2E") {
        return send_raw(app, method, path, body).await;
    }
    let url = format!("{}{path}", app.base);
    let request = match method {
        "PUT" => app.client.put(url),
        _ => app.client.post(url),
    };
    let r = request.json(body).send().await.unwrap();
    (r.status().as_u16(), r.json().await.unwrap_or(Value::Null))
}

/// Sends a request over a bare socket: HTTP clients remove `.` and `..`
/// path segments (even percent-encoded) before sending, a hostile client
/// need not.
async fn send_raw(app: &TestApp, method: &str, path: &str, body: &Value) -> (u16, Value) {
    let addr = app.app.as_ref().unwrap().http;
    let body = body.to_string();
    let request = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
        body.len()
    );
    let (status, reply) = raw_http(app, &request).await;
    (status, serde_json::from_str(&reply).unwrap_or(Value::Null))
}

async fn send_grpc(
    missions: &mut MissionsClient<tonic::transport::Channel>,
    domains: &mut DomainsClient<tonic::transport::Channel>,
    call: GrpcCall,
) -> tonic::Status {
    match call {
        GrpcCall::Create(r) => missions.create_mission(r).await.map(|_| ()),
        GrpcCall::PutDomain(r) => domains.put_domain(r).await.map(|_| ()),
        GrpcCall::Append(r) => missions.append_samples(r).await.map(|_| ()),
    }
    .expect_err("an invalid request was accepted")
}

#[tokio::test]
async fn both_transports_refuse_the_same_values_naming_the_same_field() {
    let dir = fresh_dir("invalid-values");
    let mut app = spawn_app(dir.clone(), false).await;
    let (status, v) = send_rest(&app, "PUT", "/v1/domains/gravel", &json!({})).await;
    assert_eq!(status, 200, "{v}");
    let (status, mission) = app.post("/v1/missions", &json!({"name": "target"})).await;
    assert_eq!(status, 201, "{mission}");
    let id = mission["id"].as_str().unwrap().to_string();
    let channel = grpc_channel(&app).await;
    let mut missions = MissionsClient::new(channel.clone());
    let mut domains = DomainsClient::new(channel);
    let mut checked = (0, 0);
    for row in rows(&id) {
        if let Some((method, path, body)) = &row.rest {
            let (status, problem) = send_rest(&app, method, path, body).await;
            assert_eq!(status, 400, "{} over REST: {problem}", row.what);
            let detail = problem["detail"].as_str().unwrap_or_default();
            assert!(
                detail.contains(row.field),
                "{} over REST names {}: {detail}",
                row.what,
                row.field
            );
            checked.0 += 1;
        }
        if let Some(call) = row.grpc {
            let status = send_grpc(&mut missions, &mut domains, call).await;
            assert_eq!(
                status.code(),
                tonic::Code::InvalidArgument,
                "{} over gRPC: {status:?}",
                row.what
            );
            assert!(
                status.message().contains(row.field),
                "{} over gRPC names {}: {}",
                row.what,
                row.field,
                status.message()
            );
            checked.1 += 1;
        }
    }
    assert_eq!(checked, (16, 16), "rows checked over (REST, gRPC)");
    // REST's problem names the field in its own member too.
    let (_, problem) = send_rest(
        &app,
        "POST",
        "/v1/missions",
        &json!({"name": "p", "sources": []}),
    )
    .await;
    assert_eq!(problem["field"], "sources", "{problem}");

    // Nothing stored: the one mission, the one domain, no samples.
    let (_, listed) = app.get("/v1/missions").await;
    assert_eq!(listed.as_array().map(Vec::len), Some(1), "{listed}");
    let (_, library) = app.get("/v1/domains").await;
    assert_eq!(library.as_array().map(Vec::len), Some(1), "{library}");
    let (_, page) = app.get(&format!("/v1/missions/{id}/samples")).await;
    assert_eq!(page["total"], 0, "{page}");

    // The request that once corrupted the store: refused, and the service
    // restarts on the same store and lists its missions.
    let status = send_grpc(
        &mut missions,
        &mut domains,
        create(vec![index("slip", Some(f64::NEG_INFINITY), None)], None),
    )
    .await;
    assert_eq!(status.code(), tonic::Code::InvalidArgument);
    app.stop().await;
    let mut again = spawn_app(dir.clone(), false).await;
    let (status, listed) = again.get("/v1/missions").await;
    assert_eq!(
        (status, listed.as_array().map(Vec::len)),
        (200, Some(1)),
        "{listed}"
    );
    again.stop().await;
}

#[tokio::test]
async fn times_are_stored_in_one_normalised_form_whatever_the_transport() {
    let dir = fresh_dir("times");
    let mut app = spawn_app(dir.clone(), false).await;
    send_rest(&app, "PUT", "/v1/domains/gravel", &json!({})).await;
    let (_, mission) = app
        .post(
            "/v1/missions",
            &json!({"name": "t", "indices": {"slip": {}}}),
        )
        .await;
    let id = mission["id"].as_str().unwrap().to_string();
    let (status, v) = app
        .post(
            &format!("/v1/missions/{id}/samples"),
            &json!({"samples": [{"pitch_deg": 1.0, "slip": 0.1, "time": "2026-12-16T07:57:22.50+02:00"}]}),
        )
        .await;
    assert_eq!(status, 200, "{v}");
    let mut missions = MissionsClient::new(grpc_channel(&app).await);
    missions
        .append_samples(pb::AppendSamplesRequest {
            batch_id: String::new(),
            mission_id: id.clone(),
            samples: vec![timed_sample("1797400642.5")],
        })
        .await
        .unwrap();
    let (_, page) = app.get(&format!("/v1/missions/{id}/samples")).await;
    let times: Vec<&str> = page["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["time"].as_str().unwrap())
        .collect();
    // 1797400642 s since the epoch is 2026-12-16T05:57:22Z (date -u -d @1797400642).
    assert_eq!(times, ["2026-12-16T05:57:22.5Z", "2026-12-16T05:57:22.5Z"]);
    app.stop().await;
}

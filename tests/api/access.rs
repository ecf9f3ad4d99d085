//! Access control: every endpoint refuses a missing token, a wrong token
//! and a token of the wrong scope; a rover's token writes only its own
//! mission; health and metrics stay open on the operations port.

use serde_json::{Value, json};
use travd::api::auth::{TokenConfig, hash_token};
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;

use crate::helpers::{
    fresh_dir, grpc_channel, is_event_stream, openapi, spawn_app, spawn_app_with,
};

/// A gRPC request with a bearer token.
fn with<T>(bearer: &str, message: T) -> tonic::Request<T> {
    let mut r = tonic::Request::new(message);
    r.metadata_mut()
        .insert("authorization", format!("Bearer {bearer}").parse().unwrap());
    r
}

fn token(name: &str, secret: &str, scopes: &[&str]) -> TokenConfig {
    TokenConfig {
        name: name.into(),
        sha256: hash_token(secret),
        scopes: scopes.iter().map(|s| s.to_string()).collect(),
    }
}

#[tokio::test]
async fn every_endpoint_checks_its_token_and_scope() {
    let dir = fresh_dir("access");
    // Two missions made without access control, then the service restarted
    // with tokens: a rover may ingest into m_a only.
    let mut open = spawn_app(dir.clone(), true).await;
    let mut ids = Vec::new();
    for name in ["a", "b", "spare"] {
        let (_, m) = open
            .post(
                "/v1/missions",
                &json!({"name": name, "sources": ["gravel", "bedrock"], "indices": {"slip": {}}}),
            )
            .await;
        ids.push(m["id"].as_str().unwrap().to_string());
    }
    open.stop().await;
    let (mine, theirs, spare) = (ids[0].clone(), ids[1].clone(), ids[2].clone());
    let mut app = spawn_app_with(
        dir.clone(),
        false,
        vec![
            token("control", "admin-secret", &["admin"]),
            token("dashboard", "read-secret", &["read"]),
            token("rover", "rover-secret", &[&format!("ingest:{mine}")]),
        ],
    )
    .await;
    let send = |method: &str, path: &str, bearer: Option<&str>| {
        let url = format!("{}{path}", app.base);
        let mut r = match method {
            "get" => app.client.get(&url),
            "post" => app.client.post(&url).json(&json!({})),
            "put" => app.client.put(&url).json(&json!({})),
            "patch" => app.client.patch(&url).json(&json!({})),
            "delete" => app.client.delete(&url),
            other => panic!("unexpected method {other}"),
        };
        if let Some(b) = bearer {
            r = r.bearer_auth(b);
        }
        async move {
            let r = r.send().await.unwrap();
            let status = r.status().as_u16();
            let www = r.headers().get("www-authenticate").is_some();
            let body: Value = if is_event_stream(&r) {
                Value::Null
            } else {
                r.json().await.unwrap_or(Value::Null)
            };
            (status, www, body)
        }
    };
    let doc = openapi();
    let mut checked = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        let concrete = path
            .replace("{name}", "gravel")
            .replace("{id}", &mine)
            .replace("{index}", "slip")
            .replace("{layer}", "slip");
        for method in item.as_object().unwrap().keys() {
            // The admin's deletion deletes: it gets a mission of its own.
            let concrete = if method == "delete" {
                concrete.replace(&mine, &spare)
            } else {
                concrete.clone()
            };
            let (status, www, body) = send(method, &concrete, None).await;
            assert_eq!(
                (status, www),
                (401, true),
                "{method} {path} without a token: {body}"
            );
            let (status, _, _) = send(method, &concrete, Some("not-a-token")).await;
            assert_eq!(status, 401, "{method} {path} with a wrong token");
            let is_ingest = method == "post"
                && (path.ends_with("/samples") || path.ends_with("/telemetry"))
                && path.contains("missions");
            let is_read = method == "get"
                || [
                    "/predict",
                    "/risk",
                    "/route",
                    "/routes:compare",
                    "/plan",
                    "/next-samples",
                ]
                .iter()
                .any(|end| path.ends_with(end));
            // The rover's token covers its mission's samples only; the read
            // token covers reading only.
            let (status, _, body) = send(method, &concrete, Some("rover-secret")).await;
            if is_ingest {
                assert_ne!(
                    status, 403,
                    "{method} {path}: the rover may ingest into its mission"
                );
            } else {
                assert_eq!(
                    status, 403,
                    "{method} {path} with the rover's token: {body}"
                );
            }
            let (status, _, body) = send(method, &concrete, Some("read-secret")).await;
            if is_read {
                assert_ne!(status, 403, "{method} {path} with the read token: {body}");
            } else {
                assert_eq!(status, 403, "{method} {path} with the read token: {body}");
            }
            let (status, _, body) = send(method, &concrete, Some("admin-secret")).await;
            assert!(
                status != 401 && status != 403,
                "{method} {path} as admin: {body}"
            );
            checked += 1;
        }
    }
    assert!(checked >= 17, "{checked} endpoints checked");
    // The rover cannot write another mission.
    let row = json!({"samples": [{"pitch_deg": 2.0, "slip": 0.1}]});
    let r = app
        .client
        .post(format!("{}/v1/missions/{theirs}/samples", app.base))
        .bearer_auth("rover-secret")
        .json(&row)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
    let r = app
        .client
        .post(format!("{}/v1/missions/{mine}/samples", app.base))
        .bearer_auth("rover-secret")
        .json(&row)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    // Operations stay open.
    for path in ["/healthz", "/readyz", "/metrics"] {
        let r = app
            .client
            .get(format!("{}{path}", app.ops_base()))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{path}");
    }

    // gRPC: the same rules, with health open.
    let channel = grpc_channel(&app).await;
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
    assert!(
        health
            .check(tonic_health::pb::HealthCheckRequest {
                service: String::new()
            })
            .await
            .is_ok()
    );
    let mut missions = MissionsClient::new(channel);
    let e = missions
        .list_missions(pb::ListMissionsRequest {})
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::Unauthenticated);
    assert!(
        missions
            .list_missions(with("read-secret", pb::ListMissionsRequest {}))
            .await
            .is_ok()
    );
    let e = missions
        .create_mission(with(
            "read-secret",
            pb::CreateMissionRequest {
                name: "x".into(),
                ..Default::default()
            },
        ))
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::PermissionDenied);
    let sample = pb::Sample {
        pitch_deg: 3.0,
        slip: Some(0.1),
        ..Default::default()
    };
    let e = missions
        .append_samples(with(
            "rover-secret",
            pb::AppendSamplesRequest {
                batch_id: String::new(),
                mission_id: theirs.clone(),
                samples: vec![sample.clone()],
            },
        ))
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::PermissionDenied, "{e}");
    let stream = tokio_stream::iter(vec![pb::AppendSamplesRequest {
        batch_id: String::new(),
        mission_id: theirs.clone(),
        samples: vec![sample.clone()],
    }]);
    let e = missions
        .stream_samples(with("rover-secret", stream))
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::PermissionDenied, "{e}");
    let stream = tokio_stream::iter(vec![pb::AppendSamplesRequest {
        batch_id: String::new(),
        mission_id: mine.clone(),
        samples: vec![sample],
    }]);
    let reply = missions
        .stream_samples(with("rover-secret", stream))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(reply.accepted, 1);
    app.stop().await;
}

/// The contract and its browsable page hold no data: open with tokens
/// configured, the page's assets compiled in and pointing at the document.
#[cfg(feature = "api-page")]
#[tokio::test]
async fn the_api_document_and_its_page_are_open_and_served_from_the_binary() {
    let dir = fresh_dir("api-page");
    let app = spawn_app_with(
        dir.clone(),
        false,
        vec![token("control", "admin-secret", &["admin"])],
    )
    .await;
    let get = |path: &str| {
        let request = app.client.get(format!("{}{path}", app.base));
        async move {
            let r = request.send().await.unwrap();
            let status = r.status().as_u16();
            let kind = r
                .headers()
                .get("content-type")
                .map(|v| v.to_str().unwrap().to_string())
                .unwrap_or_default();
            (status, kind, r.text().await.unwrap())
        }
    };
    let (status, kind, doc) = get("/openapi.json").await;
    assert_eq!((status, kind.as_str()), (200, "application/json"));
    let doc: Value = serde_json::from_str(&doc).unwrap();
    assert_eq!(doc, openapi(), "the served document is the generated one");
    let (status, kind, page) = get("/api/").await;
    assert_eq!(status, 200);
    assert!(kind.starts_with("text/html"), "{kind}");
    assert!(page.contains("swagger-ui"), "{page}");
    let (status, _, init) = get("/api/swagger-initializer.js").await;
    assert_eq!(status, 200);
    assert!(init.contains("/openapi.json"), "{init}");
    let (status, _, bundle) = get("/api/swagger-ui-bundle.js").await;
    assert_eq!(status, 200);
    assert!(
        bundle.len() > 100_000,
        "the bundle is {} bytes",
        bundle.len()
    );
    // The API itself still needs the token.
    let (status, _, _) = get("/v1/domains").await;
    assert_eq!(status, 401);
}

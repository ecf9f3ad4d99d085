//! Careless or hostile clients, in process (tests/limits drives the real
//! binary): bodies of other media types and foreign hosts are refused
//! before any handler, and a tiny curve step is named as such.

use serde_json::json;

use crate::helpers::{TestApp, fresh_dir, raw_http, spawn_app};

/// A raw HTTP/1.1 request; returns the status code.
async fn raw(app: &TestApp, request: String) -> u16 {
    raw_http(app, &request).await.0
}

#[tokio::test]
async fn other_media_types_and_foreign_hosts_are_refused_before_any_handler() {
    let dir = fresh_dir("admission");
    let mut app = spawn_app(dir.clone(), false).await;
    // What a web page may send cross-site without a preflight.
    let r = app
        .client
        .post(format!("{}/v1/missions", app.base))
        .header("content-type", "text/plain")
        .body(r#"{"name": "x"}"#)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 415);
    let problem: serde_json::Value = r.json().await.unwrap();
    assert!(
        problem["detail"]
            .as_str()
            .unwrap()
            .contains("application/json"),
        "{problem}"
    );
    let (_, listed) = app.get("/v1/missions").await;
    assert_eq!(listed, json!([]), "nothing was created");
    // DNS rebinding: a foreign name resolving to loopback.
    let status = raw(
        &app,
        "GET /v1/domains HTTP/1.1\r\nHost: rebind.example:8080\r\nconnection: close\r\n\r\n".into(),
    )
    .await;
    assert_eq!(status, 421);
    let addr = app.app.as_ref().unwrap().http;
    let status = raw(
        &app,
        format!("GET /v1/domains HTTP/1.1\r\nHost: {addr}\r\nOrigin: https://evil.example\r\nconnection: close\r\n\r\n"),
    )
    .await;
    assert_eq!(status, 403);
    let status = raw(
        &app,
        format!("GET /v1/domains HTTP/1.1\r\nHost: localhost:{}\r\nOrigin: http://localhost:{}\r\nconnection: close\r\n\r\n", addr.port(), addr.port()),
    )
    .await;
    assert_eq!(status, 200);
    app.stop().await;
}

#[tokio::test]
async fn a_tiny_curve_step_is_named_not_an_empty_curve() {
    let dir = fresh_dir("tiny-step");
    let mut app = spawn_app(dir.clone(), false).await;
    app.client
        .put(format!("{}/v1/domains/gravel", app.base))
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    let (_, m) = app.post("/v1/missions", &json!({"name": "m"})).await;
    let id = m["id"].as_str().unwrap();
    let (status, problem) = app
        .get(&format!("/v1/missions/{id}/curve?step=1e-300"))
        .await;
    assert_eq!(status, 413, "{problem}");
    assert!(
        problem["detail"]
            .as_str()
            .unwrap()
            .contains("step 1e-300 gives"),
        "{problem}"
    );
    app.stop().await;
}

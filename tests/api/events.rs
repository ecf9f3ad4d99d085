//! `GET /v1/missions/{id}/events`: `ready` on connect, `samples` with the
//! new total when a batch is stored, `model` when a version replaces the
//! last; a missing mission is 404; a stop ends open streams.

use std::time::Duration;

use serde_json::{Value, json};

use crate::helpers::{fresh_dir, spawn_app};
use crate::sse::next_event;

#[tokio::test]
async fn a_mission_stream_tells_of_samples_and_models_and_ends_at_stop() {
    let dir = fresh_dir("events");
    let mut app = spawn_app(dir.clone(), true).await;
    let (status, m) = app
        .post(
            "/v1/missions",
            &json!({"name": "live", "sources": ["gravel", "bedrock"], "indices": {"slip": {}}}),
        )
        .await;
    assert_eq!(status, 201, "{m}");
    let id = m["id"].as_str().unwrap().to_string();
    let (status, problem) = app.get("/v1/missions/m404/events").await;
    assert_eq!(status, 404, "{problem}");

    let mut stream = app
        .client
        .get(format!("{}/v1/missions/{id}/events", app.base))
        .send()
        .await
        .unwrap();
    assert_eq!(stream.status(), 200);
    assert_eq!(
        stream.headers()["content-type"].to_str().unwrap(),
        "text/event-stream"
    );
    let mut buffer = String::new();
    let ready = next_event(&mut stream, &mut buffer, "ready").await;
    assert_eq!(ready["mission"], id.as_str());

    let rows: Vec<Value> = (0..8)
        .map(|i| json!({"pitch_deg": 0.5 * i as f64, "slip": 0.02 * i as f64 + 0.01}))
        .collect();
    let (status, reply) = app
        .post(
            &format!("/v1/missions/{id}/samples"),
            &json!({"samples": rows}),
        )
        .await;
    assert_eq!(status, 200, "{reply}");
    let samples = next_event(&mut stream, &mut buffer, "samples").await;
    assert_eq!(
        samples,
        json!({"kind": "samples", "mission": id, "total": 8})
    );
    let model = next_event(&mut stream, &mut buffer, "model").await;
    assert_eq!(
        model,
        json!({"kind": "model", "mission": id, "index": "slip"})
    );
    let (_, view) = app.get(&format!("/v1/missions/{id}/models/slip")).await;
    assert!(view["version"].as_u64() >= Some(1), "{view}");

    // A stop must not wait on the open stream; the stream then ends.
    tokio::time::timeout(Duration::from_secs(30), app.stop())
        .await
        .expect("the service stops with a stream open");
    let rest = tokio::time::timeout(Duration::from_secs(10), async {
        while let Ok(Some(_)) = stream.chunk().await {}
    })
    .await;
    assert!(rest.is_ok(), "the stream ended at stop");
}

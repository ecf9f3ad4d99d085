//! Ingest: all or nothing, clear errors, durable across a restart.

use serde_json::json;

use crate::helpers::{fresh_dir, spawn_app};

#[tokio::test]
async fn bad_batches_are_refused_whole_and_store_nothing() {
    let dir = fresh_dir("bad");
    let mut app = spawn_app(dir.clone(), false).await;
    app.create_domain("gravel").await;
    let good = json!({"pitch_deg": 3.0, "slip": 0.1, "power_w": 20.0});
    let (status, v) = app
        .post(
            "/v1/domains/gravel/samples",
            &json!({"samples": [good, good]}),
        )
        .await;
    assert_eq!(status, 200, "{v}");
    assert_eq!(v["total"], 2);
    // One bad sample in a batch: nothing of the batch is stored.
    let bad = json!({"pitch_deg": 120.0, "slip": 0.1});
    let (status, v) = app
        .post(
            "/v1/domains/gravel/samples",
            &json!({"samples": [good, bad]}),
        )
        .await;
    assert_eq!(status, 400);
    assert_eq!(v["field"], "samples[1].pitch_deg", "{v}");
    let (_, v) = app.get("/v1/domains/gravel/samples").await;
    assert_eq!(v["samples"].as_array().unwrap().len(), 2);
    // A malformed CSV row names its line.
    let (status, v) = app
        .post_csv(
            "/v1/domains/gravel/samples",
            "domain,pitch_deg,slip,power_w\ngravel,1,0.1,20\ngravel,x,0.1,20\n",
        )
        .await;
    assert_eq!(status, 400);
    assert!(v["detail"].as_str().unwrap().contains("line 3"), "{v}");
    let (status, _) = app
        .post(
            "/v1/domains/bad%20name/samples",
            &json!({"samples": [good]}),
        )
        .await;
    assert_eq!(status, 400);
    let (status, v) = app.get("/v1/domains/nowhere/samples").await;
    assert_eq!((status, v["status"].as_u64()), (404, Some(404)));
    app.stop().await;
}

#[tokio::test]
async fn acknowledged_samples_survive_a_restart() {
    let dir = fresh_dir("restart");
    let mut app = spawn_app(dir.clone(), false).await;
    let rows: Vec<_> = (0..25)
        .map(
            |i| json!({"pitch_deg": i as f64, "slip": i as f64 / 30.0, "power_w": 20.0 + i as f64}),
        )
        .collect();
    app.create_domain("loose_sand").await;
    let (status, _) = app
        .post("/v1/domains/loose_sand/samples", &json!({"samples": rows}))
        .await;
    assert_eq!(status, 200);
    app.stop().await;
    let mut again = spawn_app(dir.clone(), true).await;
    let (_, v) = again.get("/v1/domains").await;
    // The store had data, so --demo did not load the library over it.
    assert_eq!(v.as_array().unwrap().len(), 1, "{v}");
    assert_eq!(v[0]["n_samples"], 25);
    again.stop().await;
}

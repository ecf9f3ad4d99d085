//! The sampling advisor on models learned from known curves: where two
//! sources agree below 8 degrees and part above, the advice is to sample
//! above 8 (inside the safe band); with one source that matches the
//! target, there is nothing to learn about which source holds and the pick
//! is the candidate nearest the inputs of interest; a candidate over the
//! safety bound is never suggested, its risk being `risk`'s.

use serde_json::{Value, json};

use crate::helpers::{TestApp, fresh_dir, number as f, spawn_app};

/// Slip of the two library surfaces: alike up to 8 degrees, then the
/// second climbs four times as fast.
fn flat(pitch: f64) -> f64 {
    0.05 + 0.01 * pitch
}

fn parting(pitch: f64) -> f64 {
    flat(pitch) + 0.03 * (pitch - 8.0).max(0.0)
}

/// Samples of `curve` every `step` degrees on [from, to], with a small
/// deterministic scatter.
fn rows(curve: fn(f64) -> f64, from: f64, to: f64, step: f64) -> Value {
    let n = ((to - from) / step).round() as usize + 1;
    let samples: Vec<Value> = (0..n)
        .map(|i| {
            let pitch = from + step * i as f64;
            let scatter = 0.004 * (((i * 7) % 5) as f64 - 2.0);
            json!({"pitch_deg": pitch, "slip": curve(pitch) + scatter})
        })
        .collect();
    json!({ "samples": samples })
}

async fn library(app: &TestApp) {
    for (name, curve) in [("alike", flat as fn(f64) -> f64), ("parting", parting)] {
        app.create_domain(name).await;
        let (status, v) = app
            .post(
                &format!("/v1/domains/{name}/samples"),
                &rows(curve, 0.0, 30.0, 0.5),
            )
            .await;
        assert_eq!(status, 200, "{v}");
    }
}

async fn mission(app: &TestApp, name: &str, sources: &[&str], slip: Value) -> String {
    let (status, m) = app
        .post(
            "/v1/missions",
            &json!({"name": name, "sources": sources, "indices": {"slip": slip}}),
        )
        .await;
    assert_eq!(status, 201, "{m}");
    let id = m["id"].as_str().unwrap().to_string();
    let (status, v) = app
        .post(
            &format!("/v1/missions/{id}/samples"),
            &rows(flat, 0.0, 5.0, 0.25),
        )
        .await;
    assert_eq!(status, 200, "{v}");
    app.wait_ready(&id, "slip", 1).await;
    id
}

async fn advise(app: &TestApp, id: &str, body: Value) -> Value {
    let (status, v) = app
        .post(&format!("/v1/missions/{id}/next-samples"), &body)
        .await;
    assert_eq!(status, 200, "{v}");
    v
}

#[tokio::test]
async fn the_advisor_samples_where_the_sources_part_and_never_past_the_bound() {
    let app = spawn_app(fresh_dir("sampling").to_path_buf(), false).await;
    library(&app).await;
    let id = mission(&app, "two sources", &["alike", "parting"], json!({})).await;

    let band = json!({"from": 0.0, "to": 12.0, "step": 0.5});
    let advice = advise(
        &app,
        &id,
        json!({"index": "slip", "candidate_slopes": band, "max_p_unsafe": 0.5}),
    )
    .await;
    assert_eq!(advice["candidates"], 25, "{advice}");
    assert_eq!(advice["interest_points"], 21, "{advice}");
    let top = &advice["suggestions"][0];
    let pitch = f(&top["x"][0]);
    assert!(pitch > 8.0 && pitch <= 12.0, "{advice}");
    assert!(
        (f(&top["score"]) - f(&top["information"]) - f(&top["variance_reduction"])).abs() < 1e-12
    );
    // The information term alone: where the sources agree a sample tells
    // them apart far less than where they part.
    let term = |v: &Value| f(&v["suggestions"][0]["information"]);
    let low = advise(
        &app,
        &id,
        json!({"index": "slip", "candidate_points": [[4.0]]}),
    )
    .await;
    let high = advise(
        &app,
        &id,
        json!({"index": "slip", "candidate_points": [[11.0]]}),
    )
    .await;
    assert!(term(&high) > 5.0 * term(&low), "{low} vs {high}");

    // A tight bound: only the gentle candidates are offered, and each
    // suggestion's risk is what `risk` gives for it.
    let bounded = advise(
        &app,
        &id,
        json!({"index": "slip", "candidate_slopes": band, "max_p_unsafe": 0.01,
            "y_threshold": 0.15, "count": 20}),
    )
    .await;
    let safe = bounded["safe_candidates"].as_u64().unwrap();
    assert!(safe > 0 && safe < 25, "{bounded}");
    let picks = bounded["suggestions"].as_array().unwrap();
    assert_eq!(picks.len() as u64, safe.min(20), "{bounded}");
    for p in picks {
        assert!(f(&p["p_risk"]) <= 0.01, "{p}");
        let (status, risk) = app
            .post(
                &format!("/v1/missions/{id}/risk"),
                &json!({"index": "slip", "x": [p["x"]], "y_threshold": 0.15, "p_threshold": 0.5}),
            )
            .await;
        assert_eq!(status, 200, "{risk}");
        assert!((f(&risk["points"][0]["p_risk"]) - f(&p["p_risk"])).abs() < 1e-12);
    }
    // No two picks of the batch at one input.
    let mut inputs: Vec<i64> = picks.iter().map(|p| (f(&p["x"][0]) * 2.0) as i64).collect();
    inputs.sort_unstable();
    inputs.dedup();
    assert_eq!(inputs.len(), picks.len());
}

#[tokio::test]
async fn with_one_matching_source_the_pick_is_the_candidate_nearest_the_interest() {
    let app = spawn_app(fresh_dir("sampling-one").to_path_buf(), false).await;
    library(&app).await;
    // The paper's method: one lambda per source, so one source makes one
    // component, and its lambda is near 1.
    let id = mission(&app, "one source", &["alike"], json!({"learning": "paper"})).await;
    let (_, model) = app.get(&format!("/v1/missions/{id}/models/slip")).await;
    let components = model["model"]["components"].as_array().unwrap();
    assert_eq!(components.len(), 1, "{model}");
    assert!(f(&components[0]["lambda"]) > 0.8, "{model}");
    let advice = advise(
        &app,
        &id,
        json!({"index": "slip", "candidate_slopes": {"from": 0.0, "to": 12.0, "step": 1.0},
            "interest_points": [[20.0]], "max_p_unsafe": 1.0}),
    )
    .await;
    let top = &advice["suggestions"][0];
    assert_eq!(f(&top["x"][0]), 12.0, "{advice}");
    assert_eq!(f(&top["information"]), 0.0, "{advice}");
    assert!(f(&top["variance_reduction"]) > 0.0, "{advice}");
}

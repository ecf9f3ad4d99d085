//! A mission end to end: create, stream samples, background training,
//! predictions that the exported model reproduces, risk, and a restart.

use serde_json::json;
use travd_engine::base::data::points;
use travd_engine::export::ModelExport;

use crate::helpers::{demo_rows, fresh_dir, spawn_app};

/// The sum of the `weight` of each entry of a JSON array.
fn total_weight(entries: &serde_json::Value) -> f64 {
    entries
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["weight"].as_f64().unwrap())
        .sum()
}

#[tokio::test]
async fn mission_learns_in_the_background_and_answers_queries() {
    let dir = fresh_dir("mission");
    let mut app = spawn_app(dir.clone(), true).await;
    let (_, domains) = app.get("/v1/domains").await;
    assert_eq!(domains.as_array().unwrap().len(), 9);

    let (status, m) = app
        .post("/v1/missions", &json!({"name": "rough sand climb", "sources": ["compacted_sand", "small_rocks", "gravel", "bedrock"], "indices": {"slip": {"lambda_threshold": 0.8}}, "seed": 3}))
        .await;
    assert_eq!(status, 201, "{m}");
    let id = m["id"].as_str().unwrap().to_string();
    let (status, _) = app
        .post("/v1/missions", &json!({"name": "x", "sources": ["nope"]}))
        .await;
    assert_eq!(status, 404);

    // Before any sample there is no model, and queries say so.
    let (_, model) = app.get(&format!("/v1/missions/{id}/models/slip")).await;
    assert_eq!(model["status"], "insufficient_data");
    let (status, _) = app
        .post(
            &format!("/v1/missions/{id}/predict"),
            &json!({"index": "slip", "x": [[5.0]]}),
        )
        .await;
    assert_eq!(status, 409);

    let rows = demo_rows("rough_sand", 5.0);
    let (status, v) = app
        .post(
            &format!("/v1/missions/{id}/samples"),
            &json!({"samples": rows}),
        )
        .await;
    assert_eq!(status, 200, "{v}");
    let model = app.wait_ready(&id, "slip", 1).await;
    assert_eq!(model["trained_on"].as_u64().unwrap() as usize, rows.len());

    let x: Vec<Vec<f64>> = (0..=6).map(|i| vec![5.0 * i as f64]).collect();
    let (status, p) = app
        .post(
            &format!("/v1/missions/{id}/predict"),
            &json!({"index": "slip", "x": x, "components": true}),
        )
        .await;
    assert_eq!(status, 200, "{p}");
    assert_eq!(p["model_version"], model["version"]);
    // Unasked, the points leave their components out and the answer is
    // otherwise the same.
    let (status, summary) = app
        .post(
            &format!("/v1/missions/{id}/predict"),
            &json!({"index": "slip", "x": x}),
        )
        .await;
    assert_eq!(status, 200, "{summary}");
    let mut without = p.clone();
    for point in without["points"].as_array_mut().unwrap() {
        point.as_object_mut().unwrap().remove("components");
    }
    assert_eq!(summary, without);
    let source_weight = total_weight(&summary["sources"]);
    assert!((source_weight - 1.0).abs() < 1e-12, "{summary}");
    // The exported model (with its training data) recomputes every answer.
    let export: ModelExport = serde_json::from_value(model["model"].clone()).unwrap();
    let rebuilt = export.to_model().unwrap();
    let q = points(&x).unwrap();
    let mix = rebuilt.predict(q.as_ref()).unwrap();
    for (i, point) in p["points"].as_array().unwrap().iter().enumerate() {
        let obs = mix.observation(i);
        assert!((obs.mean() - point["mean"].as_f64().unwrap()).abs() < 1e-12);
        assert!((obs.variance() - point["variance"].as_f64().unwrap()).abs() < 1e-12);
        let w = total_weight(&point["components"]);
        assert!((w - 1.0).abs() < 1e-12);
    }

    let (status, r) = app
        .post(&format!("/v1/missions/{id}/risk"), &json!({"index": "slip", "x": [[2.0], [25.0]], "y_threshold": 0.6, "p_threshold": 0.1, "cvar_alpha": 0.9}))
        .await;
    assert_eq!(status, 200, "{r}");
    for point in r["points"].as_array().unwrap() {
        let p_risk = point["p_risk"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&p_risk));
        assert_eq!(point["label"], if p_risk >= 0.1 { "high" } else { "low" });
    }
    let (status, _) = app
        .post(
            &format!("/v1/missions/{id}/risk"),
            &json!({"index": "slip", "x": [[2.0]], "y_threshold": 0.6, "p_threshold": 1.5}),
        )
        .await;
    assert_eq!(status, 400);
    let (status, _) = app
        .post(
            &format!("/v1/missions/{id}/predict"),
            &json!({"index": "power", "x": [[2.0]]}),
        )
        .await;
    assert_eq!(status, 404, "the mission models slip only");

    // After a restart the mission, its samples and its model come back.
    app.stop().await;
    let mut again = spawn_app(dir.clone(), false).await;
    let back = again.wait_ready(&id, "slip", 1).await;
    assert_eq!(back["trained_on"], model["trained_on"]);
    let (_, p2) = again
        .post(
            &format!("/v1/missions/{id}/predict"),
            &json!({"index": "slip", "x": x, "components": true}),
        )
        .await;
    assert_eq!(
        p2["points"], p["points"],
        "same data, same seed: same model"
    );
    again.stop().await;
}

/// `n` gentle-slope samples of a logistic slip curve with noise, seeded.
fn gentle_rows(n: usize, seed: u64) -> Vec<serde_json::Value> {
    let mut rng = travd_engine::base::rng::SeededRng::new(seed);
    (0..n)
        .map(|_| {
            let pitch = rng.uniform_in(-2.0, 8.0);
            let slip = 1.0 / (1.0 + (-(pitch - 14.0) / 3.0).exp()) + 0.03 * rng.normal();
            json!({"pitch_deg": pitch, "slip": slip, "power_w": 20.0})
        })
        .collect()
}

/// A growing mission's retrain searches sigma_T around its last model's
/// until its samples have doubled since the last search over the whole
/// grid, and the model says which search it had; after a restart the
/// record still says so.
#[tokio::test]
async fn a_growing_mission_searches_around_its_last_sigma_until_its_samples_double() {
    let dir = fresh_dir("warm-start");
    let mut app = spawn_app(dir.clone(), true).await;
    let (status, m) = app
        .post("/v1/missions", &json!({"name": "long drive", "sources": ["compacted_sand", "small_rocks", "gravel", "bedrock"], "indices": {"slip": {}}}))
        .await;
    assert_eq!(status, 201, "{m}");
    let id = m["id"].as_str().unwrap().to_string();
    let mut total = 0;
    let mut searched = Vec::new();
    for (add, seed) in [(100, 1), (60, 2), (50, 3)] {
        let (status, v) = app
            .post(
                &format!("/v1/missions/{id}/samples"),
                &json!({"samples": gentle_rows(add, seed)}),
            )
            .await;
        assert_eq!(status, 200, "{v}");
        total += add;
        let model = app.wait_trained_on(&id, "slip", total).await;
        assert_eq!(model["model"]["n_target"], total);
        searched.push(model["model"]["search"]["full_search_samples"].clone());
    }
    // 100: the first search is over the grid; 160 < 2 x 100: around the
    // last sigma_T; 210 >= 200: over the grid again.
    assert_eq!(searched, [json!(100), json!(100), json!(210)]);
    app.stop().await;
    let mut again = spawn_app(dir.clone(), false).await;
    let back = again.wait_trained_on(&id, "slip", total).await;
    assert_eq!(back["model"]["search"]["full_search_samples"], 210);
    again.stop().await;
}

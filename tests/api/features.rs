//! A mission on pitch and roll: created over REST (sources without a
//! feature refused by name), trained from CSV samples that carry roll,
//! queried with two-value points, drawn along pitch at a given roll, and
//! driven along a route whose segments give their roll.

use serde_json::{Value, json};

use crate::helpers::{demo_rows, fresh_dir, number as f, spawn_app};

#[tokio::test]
async fn a_pitch_and_roll_mission_trains_and_answers_in_two_dimensions() {
    let dir = fresh_dir("features");
    let app = spawn_app(dir.clone(), true).await;
    let sources = ["compacted_sand", "small_rocks", "gravel", "bedrock"];
    // The bundled library has roll on every sample, roughness on none.
    let (status, refused) = app
        .post(
            "/v1/missions",
            &json!({"name": "rough", "sources": sources, "features": ["pitch_deg", "roughness_m"]}),
        )
        .await;
    assert_eq!(status, 409, "{refused}");
    let detail = refused["detail"].as_str().unwrap();
    assert!(
        detail.contains("roughness_m") && detail.contains("bedrock"),
        "{detail}"
    );
    let (status, _) = app
        .post(
            "/v1/missions",
            &json!({"name": "order", "sources": sources, "features": ["roll_deg", "pitch_deg"]}),
        )
        .await;
    assert_eq!(status, 400);

    let (status, m) = app
        .post("/v1/missions", &json!({"name": "sidehill", "sources": sources, "features": ["pitch_deg", "roll_deg"], "indices": {"slip": {}}}))
        .await;
    assert_eq!(status, 201, "{m}");
    assert_eq!(m["features"], json!(["pitch_deg", "roll_deg"]));
    let id = m["id"].as_str().unwrap().to_string();

    // A sample without roll cannot train a roll model: refused, nothing stored.
    let (status, bad) = app
        .post(
            &format!("/v1/missions/{id}/samples"),
            &json!({"samples": [{"pitch_deg": 2.0, "slip": 0.1}]}),
        )
        .await;
    assert_eq!(status, 400, "{bad}");
    assert_eq!(bad["field"], "samples[0].roll_deg");
    let (_, page) = app.get(&format!("/v1/missions/{id}/samples")).await;
    assert_eq!(page["total"], 0);

    let rows = demo_rows("rough_sand", 5.0);
    assert!(rows.iter().all(|r| r["roll_deg"].is_number()));
    let (status, v) = app
        .post(
            &format!("/v1/missions/{id}/samples"),
            &json!({"samples": rows}),
        )
        .await;
    assert_eq!(status, 200, "{v}");
    let model = app.wait_ready(&id, "slip", 1).await;
    assert_eq!(model["model"]["features"], json!(["pitch_deg", "roll_deg"]));

    // Points are [pitch, roll]; [pitch] alone is refused.
    let (status, p) = app
        .post(
            &format!("/v1/missions/{id}/predict"),
            &json!({"index": "slip", "x": [[5.0, 0.0], [18.0, 0.0], [18.0, 3.0]]}),
        )
        .await;
    assert_eq!(status, 200, "{p}");
    let points = p["points"].as_array().unwrap();
    assert_eq!(points[2]["x"], json!([18.0, 3.0]));
    assert!(
        f(&points[1]["mean"]) > f(&points[0]["mean"]),
        "slip rises with pitch"
    );
    let (status, _) = app
        .post(
            &format!("/v1/missions/{id}/predict"),
            &json!({"index": "slip", "x": [[5.0]]}),
        )
        .await;
    assert_eq!(status, 400);

    // The curve runs along pitch at the roll asked for (0 by default).
    let (status, c) = app
        .get(&format!(
            "/v1/missions/{id}/curve?index=slip&from=0&to=18&step=9&roll_deg=3"
        ))
        .await;
    assert_eq!(status, 200, "{c}");
    let xs: Vec<Value> = c["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["x"].clone())
        .collect();
    assert_eq!(
        xs,
        [json!([0.0, 3.0]), json!([9.0, 3.0]), json!([18.0, 3.0])]
    );
    assert_eq!(f(&c["points"][2]["mean"]), f(&points[2]["mean"]));
    let (_, flat) = app
        .get(&format!(
            "/v1/missions/{id}/curve?index=slip&from=18&to=18&step=1"
        ))
        .await;
    assert_eq!(flat["points"][0]["x"], json!([18.0, 0.0]));
    let (status, _) = app
        .get(&format!(
            "/v1/missions/{id}/curve?index=slip&roughness_m=0.01"
        ))
        .await;
    assert_eq!(status, 400, "the mission does not model roughness");

    // A route's segments give their roll; on a library domain the
    // reference is fitted on pitch and roll too.
    let route = |segments: Value| json!({"speed_m_s": 0.05, "samples": 2000, "segments": segments});
    let (status, r) = app
        .post(&format!("/v1/missions/{id}/route"), &route(json!([
            {"length_m": 10.0, "pitch_deg": 18.0, "roll_deg": 3.0},
            {"length_m": 10.0, "pitch_deg": 12.0, "roll_deg": 0.0, "terrain": [{"domain": "gravel"}]}])))
        .await;
    assert_eq!(status, 200, "{r}");
    let (_, risk) = app
        .post(
            &format!("/v1/missions/{id}/risk"),
            &json!({"index": "slip", "x": [[18.0, 3.0]], "y_threshold": 0.6, "p_threshold": 0.1}),
        )
        .await;
    assert!((f(&r["segments"][0]["p_risk"]) - f(&risk["points"][0]["p_risk"])).abs() < 1e-12);
    let (status, missing) = app
        .post(
            &format!("/v1/missions/{id}/route"),
            &route(json!([{"length_m": 10.0, "pitch_deg": 18.0}])),
        )
        .await;
    assert_eq!(status, 400);
    assert_eq!(missing["field"], "segments[0].roll_deg");
}

//! `POST /v1/missions/{id}/route` on a trained demo mission: the answer
//! agrees with the point queries, reports every segment, names the models
//! that answered, and refuses bad routes with the field named.

use serde_json::json;

use crate::helpers::{demo_rows, fresh_dir, number as f, spawn_app};

#[tokio::test]
async fn a_route_is_evaluated_from_the_joint_predictive() {
    let dir = fresh_dir("routes");
    let app = spawn_app(dir.clone(), true).await;
    let (status, m) = app
        .post("/v1/missions", &json!({"name": "route climb", "sources": ["compacted_sand", "small_rocks", "gravel", "bedrock"]}))
        .await;
    assert_eq!(status, 201, "{m}");
    let id = m["id"].as_str().unwrap().to_string();
    let rows = demo_rows("rough_sand", 5.0);
    let (status, v) = app
        .post(
            &format!("/v1/missions/{id}/samples"),
            &json!({"samples": rows}),
        )
        .await;
    assert_eq!(status, 200, "{v}");
    app.wait_ready(&id, "slip", 1).await;
    app.wait_ready(&id, "power", 1).await;

    // One segment: its risk is the point risk (exactly for the segment,
    // within four standard errors for the route's Monte Carlo).
    let (_, point) = app
        .post(
            &format!("/v1/missions/{id}/risk"),
            &json!({"index": "slip", "x": [[11.0]], "y_threshold": 0.6, "p_threshold": 0.1}),
        )
        .await;
    let p_point = f(&point["points"][0]["p_risk"]);
    let (status, one) = app
        .post(
            &format!("/v1/missions/{id}/route"),
            &json!({"segments": [{"length_m": 20.0, "pitch_deg": 11.0}], "speed_m_s": 0.05}),
        )
        .await;
    assert_eq!(status, 200, "{one}");
    assert!((f(&one["segments"][0]["p_risk"]) - p_point).abs() < 1e-12);
    let se = f(&one["p_safe"]["standard_error"]);
    assert!(
        (f(&one["p_risk"]) - p_point).abs() < 4.0 * se + 1e-12,
        "{one}"
    );
    assert_eq!(one["samples"], 20_000);
    assert_eq!(one["noise"], "observed");

    // A route over the mission's surface, a library domain, a classifier's
    // mixture and a descent.
    let body = json!({
        "speed_m_s": 0.05,
        "energy_budget_j": 1.0e9,
        "segments": [
            {"length_m": 10.0, "pitch_deg": 4.0},
            {"length_m": 15.0, "pitch_deg": 14.0},
            {"length_m": 15.0, "pitch_deg": 14.0, "terrain": [{"domain": "gravel"}]},
            {"length_m": 8.0, "pitch_deg": 9.0, "terrain": [{"mission": id, "probability": 0.4}, {"domain": "bedrock", "probability": 0.6}]},
            {"length_m": 12.0, "pitch_deg": -6.0}
        ]
    });
    let (status, r) = app.post(&format!("/v1/missions/{id}/route"), &body).await;
    assert_eq!(status, 200, "{r}");
    let segments = r["segments"].as_array().unwrap();
    assert_eq!(segments.len(), 5);
    let terrains: Vec<String> = r["terrains"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            t["mission"]
                .as_str()
                .or(t["domain"].as_str())
                .unwrap()
                .to_string()
        })
        .collect();
    assert_eq!(terrains, [id.as_str(), "gravel", "bedrock"]);
    assert!(
        r["terrains"]
            .as_array()
            .unwrap()
            .iter()
            .all(|t| t["power_version"].is_u64())
    );
    // The descent: braked at the commanded speed, 12 m / 0.05 m/s.
    let descent = &segments[4];
    assert_eq!(descent["descent"], true);
    assert!(descent["slip"].is_null());
    assert_eq!(f(&descent["p_risk"]), 0.0);
    assert!((f(&descent["time_s"]["median"]) - 240.0).abs() < 1e-9);
    // Climbs: time at least length / speed less what negative slip gives,
    // the interval around the median, energy present.
    for s in &segments[..4] {
        let t = &s["time_s"];
        assert!(f(&t["lower"]) <= f(&t["median"]) && f(&t["median"]) <= f(&t["upper"]));
        let e = &s["energy_j"];
        assert!(f(&e["lower"]) <= f(&e["median"]) && f(&e["median"]) <= f(&e["upper"]));
        assert!(f(&s["p_risk"]) >= f(&s["p_stuck"]));
    }
    let riskiest = r["riskiest_segment"].as_u64().unwrap() as usize;
    let max = segments[..4]
        .iter()
        .map(|s| f(&s["p_risk"]))
        .fold(0.0, f64::max);
    assert_eq!(f(&segments[riskiest]["p_risk"]), max);
    // The route is no safer than its riskiest climb, and no riskier than
    // all its climbs' risks added.
    let total: f64 = segments.iter().map(|s| f(&s["p_risk"])).sum();
    let p = f(&r["p_risk"]);
    let se = f(&r["p_safe"]["standard_error"]);
    assert!(
        p >= max - 4.0 * se && p <= total + 4.0 * se,
        "{p} vs {max}, {total}"
    );
    // Whole-route time: at least every segment's lower bound added.
    let lower_sum: f64 = segments.iter().map(|s| f(&s["time_s"]["lower"])).sum();
    assert!(f(&r["time_s"]["median"]) >= lower_sum);
    // A budget no finite draw reaches is exceeded exactly when stuck.
    assert_eq!(f(&r["p_over_budget"]["p"]), f(&r["p_stuck"]["p"]));
    // The same request gives the same answer (fixed seed).
    let (_, again) = app.post(&format!("/v1/missions/{id}/route"), &body).await;
    assert_eq!(again, r);

    // Routes compared: ranked by risk, answers in request order, each the
    // answer `/route` gives.
    let steep = json!({"name": "steep", "speed_m_s": 0.05, "segments": [{"length_m": 30.0, "pitch_deg": 16.0}]});
    let gentle = json!({"name": "gentle", "speed_m_s": 0.05, "segments": [{"length_m": 30.0, "pitch_deg": 6.0}, {"length_m": 40.0, "pitch_deg": 7.0}]});
    let (status, c) = app
        .post(
            &format!("/v1/missions/{id}/routes:compare"),
            &json!({"routes": [steep, gentle]}),
        )
        .await;
    assert_eq!(status, 200, "{c}");
    let ranking = c["ranking"].as_array().unwrap();
    assert_eq!(
        (ranking[0]["name"].as_str(), ranking[0]["route"].as_u64()),
        (Some("gentle"), Some(1))
    );
    assert!(f(&ranking[0]["p_risk"]) < f(&ranking[1]["p_risk"]));
    let (_, alone) = app
        .post(
            &format!("/v1/missions/{id}/route"),
            &json!({"speed_m_s": 0.05, "segments": [{"length_m": 30.0, "pitch_deg": 16.0}]}),
        )
        .await;
    assert_eq!(c["routes"][0], alone);
    let (status, _) = app
        .post(
            &format!("/v1/missions/{id}/routes:compare"),
            &json!({"routes": []}),
        )
        .await;
    assert_eq!(status, 400);

    // Refusals name the field.
    for (body, status, field) in [
        (
            json!({"segments": [{"length_m": 1.0, "pitch_deg": 5.0, "roll_deg": 2.0}], "speed_m_s": 0.05}),
            400,
            "segments[0].roll_deg",
        ),
        (
            json!({"segments": [{"length_m": 0.0, "pitch_deg": 5.0}], "speed_m_s": 0.05}),
            400,
            "segments[0].length_m",
        ),
        (
            json!({"segments": [{"length_m": 1.0, "pitch_deg": 5.0, "terrain": [{"domain": "gravel", "probability": 0.5}, {"domain": "bedrock", "probability": 0.2}]}], "speed_m_s": 0.05}),
            400,
            "segments[0].terrain",
        ),
        (
            json!({"segments": [{"length_m": 1.0, "pitch_deg": 5.0}], "speed_m_s": 0.05, "samples": 200000, "seed": 1}),
            200,
            "",
        ),
        (
            json!({"segments": vec![json!({"length_m": 1.0, "pitch_deg": 5.0}); 60], "speed_m_s": 0.05, "samples": 200000}),
            400,
            "samples",
        ),
        (
            json!({"segments": [{"length_m": 1.0, "pitch_deg": 5.0, "terrain": [{"domain": "nowhere"}]}], "speed_m_s": 0.05}),
            404,
            "",
        ),
        // More terrain choices than a segment takes is a wrong value, not
        // a request to split.
        (
            json!({"segments": [{"length_m": 1.0, "pitch_deg": 5.0}, {"length_m": 1.0, "pitch_deg": 5.0,
                   "terrain": vec![json!({"domain": "gravel", "probability": 0.1}); 9]}], "speed_m_s": 0.05}),
            400,
            "segments[1].terrain",
        ),
        (
            json!({"segments": [{"length_m": 1.0, "pitch_deg": 5.0}], "speed_m_s": 0.05, "samples": 347.5}),
            400,
            "samples",
        ),
        (
            json!({"segments": [{"length_m": 1.0, "pitch_deg": 5.0}], "speed_m_s": 0.05, "seed": -1}),
            400,
            "seed",
        ),
    ] {
        let (got, answer) = app.post(&format!("/v1/missions/{id}/route"), &body).await;
        assert_eq!(got, status, "{answer}");
        if !field.is_empty() {
            assert_eq!(answer["field"], field, "{answer}");
        }
    }
    // JSON Schema's integers include 347.0: the same answer as 347.
    let leg = json!([{"length_m": 5.0, "pitch_deg": 12.0}]);
    let (_, whole) = app
        .post(
            &format!("/v1/missions/{id}/route"),
            &json!({"segments": leg, "speed_m_s": 0.05, "samples": 347, "seed": 7}),
        )
        .await;
    let (status, float) = app
        .post(
            &format!("/v1/missions/{id}/route"),
            &json!({"segments": leg, "speed_m_s": 0.05, "samples": 347.0, "seed": 7.0}),
        )
        .await;
    assert_eq!(status, 200, "{float}");
    assert_eq!(
        (float["samples"].clone(), float["seed"].clone()),
        (json!(347), json!(7))
    );
    assert_eq!(float["p_safe"], whole["p_safe"]);
    let (status, c) = app
        .post(
            &format!("/v1/missions/{id}/routes:compare"),
            &json!({"routes": [{"segments": leg, "speed_m_s": 0.05, "samples": 0.5}]}),
        )
        .await;
    assert_eq!(
        (status, c["field"].clone()),
        (400, json!("routes[0].samples")),
        "{c}"
    );
    let (status, _) = app
        .post(
            "/v1/missions/m-none/route",
            &json!({"segments": [{"length_m": 1.0, "pitch_deg": 5.0}], "speed_m_s": 0.05}),
        )
        .await;
    assert_eq!(status, 404);
}

//! Correcting a mission with `PATCH /v1/missions/{id}`: what it gives
//! changes and nothing else, a change of settings or sources retrains and
//! the new version records what it was learned with, a name alone does not
//! retrain, and a bad change is refused naming its field with nothing
//! changed.

use serde_json::{Value, json};

use crate::helpers::{TestApp, demo_rows, fresh_dir, spawn_app};

async fn patch(app: &TestApp, id: &str, body: Value) -> (u16, Value) {
    let r = app
        .client
        .patch(format!("{}/v1/missions/{id}", app.base))
        .json(&body)
        .send()
        .await
        .unwrap();
    (r.status().as_u16(), r.json().await.unwrap_or(Value::Null))
}

fn sources_of(model: &Value) -> Vec<String> {
    let mut names: Vec<String> = model["model"]["components"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["source"].as_str().unwrap().to_string())
        .collect();
    names.dedup();
    names
}

#[tokio::test]
async fn a_changed_mission_retrains_with_what_it_was_given_and_keeps_the_rest() {
    let dir = fresh_dir("corrections");
    let mut app = spawn_app(dir.clone(), true).await;
    let (status, m) = app
        .post(
            "/v1/missions",
            &json!({"name": "dune", "sources": ["gravel", "bedrock"], "indices": {"slip": {}}}),
        )
        .await;
    assert_eq!(status, 201, "{m}");
    let id = m["id"].as_str().unwrap().to_string();
    let rows = demo_rows("rough_sand", 6.0);
    let (status, _) = app
        .post(
            &format!("/v1/missions/{id}/samples"),
            &json!({"samples": rows}),
        )
        .await;
    assert_eq!(status, 200);
    let first = app.wait_ready(&id, "slip", 1).await;
    assert_eq!(
        (
            first["model"]["method"].as_str(),
            first["model"]["lambda_threshold"].as_f64()
        ),
        (Some("marginal_open"), Some(0.8))
    );

    // Refused changes name their field and change nothing.
    let before = app.get(&format!("/v1/missions/{id}")).await.1;
    for (body, status, field) in [
        (
            json!({"indices": {"power": {"learning": "paper"}}}),
            409,
            Some("indices.power"),
        ),
        (
            json!({"indices": {"slip": {"lambda_threshold": 3}}}),
            400,
            Some("indices.slip.lambda_threshold"),
        ),
        (
            json!({"indices": {"slip": {"learning": "magic"}}}),
            400,
            Some("indices.slip.learning"),
        ),
        (
            json!({"sources": ["gravel", "basalt9"]}),
            404,
            Some("sources[1]"),
        ),
        (json!({"sources": []}), 400, Some("sources")),
        (json!({"name": " "}), 400, Some("name")),
        (json!({"colour": "red"}), 400, None),
        (json!({"name": null}), 400, Some("name")),
        (json!({"indices": null}), 400, Some("indices")),
        (json!({"indices": {}}), 400, Some("indices")),
    ] {
        let (got, problem) = patch(&app, &id, body.clone()).await;
        assert_eq!(got, status, "{body}: {problem}");
        if let Some(field) = field {
            assert_eq!(problem["field"], field, "{body}: {problem}");
        }
    }
    assert_eq!(app.get(&format!("/v1/missions/{id}")).await.1, before);
    let (status, _) = patch(&app, "m999", json!({"name": "x"})).await;
    assert_eq!(status, 404);

    // New settings: the next version is learned with them.
    let (status, changed) = patch(
        &app,
        &id,
        json!({"indices": {"slip": {"learning": "paper", "lambda_threshold": 0.5}}}),
    )
    .await;
    assert_eq!(status, 200, "{changed}");
    assert_eq!(
        changed["indices"]["slip"],
        json!({"learning": "paper", "lambda_threshold": 0.5})
    );
    assert_eq!(
        (changed["name"].as_str(), &changed["sources"]),
        (Some("dune"), &json!(["gravel", "bedrock"]))
    );
    let second = app.wait_ready(&id, "slip", 2).await;
    assert_eq!(
        (
            second["model"]["method"].as_str(),
            second["model"]["lambda_threshold"].as_f64()
        ),
        (Some("paper"), Some(0.5))
    );
    assert_eq!(
        second["trained_on"], first["trained_on"],
        "the same samples"
    );

    // New sources: the next version conditions on them alone.
    let (status, changed) = patch(&app, &id, json!({"sources": ["gravel"]})).await;
    assert_eq!(status, 200, "{changed}");
    assert_eq!(changed["default_sources"], false);
    let third = app.wait_ready(&id, "slip", 3).await;
    assert_eq!(sources_of(&third), ["gravel"]);
    assert_eq!(third["model"]["method"], "paper", "settings kept");

    // A name alone changes no model: nothing is retrained.
    let (status, changed) = patch(&app, &id, json!({"name": "dune, corrected"})).await;
    assert_eq!(status, 200, "{changed}");
    let (_, model) = app.get(&format!("/v1/missions/{id}/models/slip")).await;
    assert_eq!(
        (model["status"].as_str(), model["version"].as_u64()),
        (Some("ready"), Some(3))
    );
    assert_eq!(
        app.get(&format!("/v1/missions/{id}")).await.1["name"],
        "dune, corrected"
    );

    // Back to the library's default sources.
    let (status, changed) = patch(&app, &id, json!({"sources": null})).await;
    assert_eq!(status, 200, "{changed}");
    assert_eq!(changed["default_sources"], true);
    assert!(
        changed["sources"].as_array().unwrap().len() > 2,
        "{changed}"
    );
    let fourth = app.wait_ready(&id, "slip", 4).await;
    assert!(sources_of(&fourth).len() > 2, "{fourth}");
    app.stop().await;
}

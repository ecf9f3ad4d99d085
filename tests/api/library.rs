//! The source library: reference GPRs refitted in the background per data
//! version, deletion guarded while missions use a domain, promotion of a
//! mission's samples to a new source domain, and the OpenAPI document.

use serde_json::json;

use crate::helpers::{
    assert_schema, demo_rows, fresh_dir, is_event_stream, openapi, spawn_app, wait_reference,
};

#[tokio::test]
async fn library_changes_refit_references_and_missions_promote_to_sources() {
    let doc = openapi();
    let dir = fresh_dir("library");
    let mut app = spawn_app(dir.clone(), true).await;
    let first = wait_reference(&app, "bedrock", "slip").await;
    let version = first["data_version"].as_u64().unwrap();
    // New samples move the data version; the refit follows in the background
    // and the view shows the last fit meanwhile.
    let (status, _) = app
        .post(
            "/v1/domains/bedrock/samples",
            &json!({"samples": [{"pitch_deg": 29.0, "slip": 0.3}]}),
        )
        .await;
    assert_eq!(status, 200);
    let refit = wait_reference(&app, "bedrock", "slip").await;
    assert!(refit["data_version"].as_u64().unwrap() > version);
    assert_eq!(
        refit["model"]["n_training"].as_u64().unwrap(),
        first["model"]["n_training"].as_u64().unwrap() + 1
    );

    let (status, m) = app
        .post("/v1/missions", &json!({"name": "scout", "sources": ["bedrock", "gravel"], "indices": {"slip": {}}, "seed": 2}))
        .await;
    assert_eq!(status, 201);
    let id = m["id"].as_str().unwrap().to_string();
    let r = app
        .client
        .delete(format!("{}/v1/domains/bedrock", app.base))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 409, "a domain a mission uses is not deleted");
    let v: serde_json::Value = r.json().await.unwrap();
    assert!(v["detail"].as_str().unwrap().contains(&id), "{v}");

    // Promotion: nothing to promote yet, then the mission's samples become a
    // source domain with provenance, usable by the next mission.
    let (status, _) = app
        .post(
            &format!("/v1/missions/{id}/promote"),
            &json!({"domain": "scout_site"}),
        )
        .await;
    assert_eq!(status, 409);
    let rows = demo_rows("rough_sand", 6.0);
    let (status, _) = app
        .post(
            &format!("/v1/missions/{id}/samples"),
            &json!({"samples": rows}),
        )
        .await;
    assert_eq!(status, 200);
    let (status, v) = app
        .post(
            &format!("/v1/missions/{id}/promote"),
            &json!({"domain": "gravel"}),
        )
        .await;
    assert_eq!(status, 409, "an existing name is refused: {v}");
    let (status, d) = app
        .post(
            &format!("/v1/missions/{id}/promote"),
            &json!({"domain": "scout_site"}),
        )
        .await;
    assert_eq!(status, 201, "{d}");
    assert_schema(&doc, "SourceDomain", &d);
    assert!(d["provenance"].as_str().unwrap().contains(&id), "{d}");
    let (_, samples) = app.get("/v1/domains/scout_site/samples").await;
    assert_eq!(samples["samples"].as_array().unwrap().len(), rows.len());
    assert!(
        samples["samples"]
            .as_array()
            .unwrap()
            .iter()
            .all(|s| s["domain"] == "scout_site")
    );
    let promoted = wait_reference(&app, "scout_site", "slip").await;
    assert_eq!(
        promoted["model"]["n_training"].as_u64().unwrap() as usize,
        rows.len()
    );
    let (status, next) = app
        .post(
            "/v1/missions",
            &json!({"name": "next", "sources": ["scout_site", "gravel"]}),
        )
        .await;
    assert_eq!(status, 201, "today's target is tomorrow's source");
    // The undo of a promotion: the promoted domain is deleted like any
    // other, refused while a live mission uses it.
    let next = next["id"].as_str().unwrap();
    let delete = |path: String| app.client.delete(format!("{}{path}", app.base)).send();
    let r = delete("/v1/domains/scout_site".into()).await.unwrap();
    assert_eq!(r.status(), 409);
    let v: serde_json::Value = r.json().await.unwrap();
    assert!(v["detail"].as_str().unwrap().contains(next), "{v}");
    let r = delete(format!("/v1/missions/{next}")).await.unwrap();
    assert_eq!(r.status(), 204);
    let r = delete("/v1/domains/scout_site".into()).await.unwrap();
    assert_eq!(r.status(), 204, "used only by a deleted mission");
    let (status, _) = app.get("/v1/domains/scout_site/samples").await;
    assert_eq!(status, 404);

    // An unused domain can be deleted, and then it is gone.
    let r = app
        .client
        .delete(format!("{}/v1/domains/loose_sand", app.base))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let (status, _) = app.get("/v1/domains/loose_sand/models/slip").await;
    assert_eq!(status, 404);

    // The OpenAPI document: every documented path is served (a handler's
    // answer, never the fallback's "no such path").
    let (status, spare) = app
        .post(
            "/v1/missions",
            &json!({"name": "spare", "sources": ["gravel"]}),
        )
        .await;
    assert_eq!(status, 201);
    let spare = spare["id"].as_str().unwrap().to_string();
    let (status, served) = app.get("/openapi.json").await;
    assert_eq!((status, &served), (200, &doc));
    for (path, item) in doc["paths"].as_object().unwrap() {
        let concrete = path
            .replace("{name}", "gravel")
            .replace("{id}", &id)
            .replace("{index}", "slip");
        for method in item.as_object().unwrap().keys() {
            let url = format!("{}{concrete}", app.base);
            let request = match method.as_str() {
                "get" => app.client.get(&url),
                "post" => app.client.post(&url).json(&json!({})),
                "put" | "patch" => app
                    .client
                    .request(method.to_uppercase().parse().unwrap(), &url)
                    .json(&json!({"unknown": 1})),
                // Deleting gravel is refused (missions use it), and the
                // mission deleted is a spare: safe to probe.
                "delete" => app.client.delete(url.replace(&id, &spare)),
                other => panic!("unexpected method {other}"),
            };
            let r = request.send().await.unwrap();
            let status = r.status().as_u16();
            let body = if is_event_stream(&r) {
                String::new()
            } else {
                r.text().await.unwrap()
            };
            assert!(
                !(status == 404 && body.contains("no such path")) && status != 405,
                "{method} {path} is documented but not served ({status})"
            );
        }
    }
    app.wait_ready(&id, "slip", 1).await;
    let r = app
        .client
        .get(format!("{}/metrics", app.ops_base()))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let metrics = r.text().await.unwrap();
    for name in [
        "travd_http_requests_total",
        "travd_ingested_samples_total",
        "travd_training_seconds",
        "travd_model_version",
    ] {
        assert!(metrics.contains(name), "/metrics lacks {name}");
    }
    app.stop().await;
}

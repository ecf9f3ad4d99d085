//! A store with undecodable records still starts: every other mission is
//! served, the bad records are quarantined, reported by `/readyz` and
//! counted in `/metrics`.

use serde_json::{Value, json};
use travd::store::sled_store::SledStore;

use crate::helpers::{fresh_dir, spawn_app};

#[tokio::test]
async fn undecodable_records_are_quarantined_and_everything_else_is_served() {
    let dir = fresh_dir("quarantine");
    let mut app = spawn_app(dir.clone(), false).await;
    let (status, v) = app
        .client
        .put(format!("{}/v1/domains/gravel", app.base))
        .json(&json!({}))
        .send()
        .await
        .map(|r| (r.status().as_u16(), r))
        .unwrap();
    assert_eq!(status, 200, "{:?}", v.text().await);
    let mut ids = Vec::new();
    for name in ["first", "second"] {
        let (status, m) = app.post("/v1/missions", &json!({"name": name})).await;
        assert_eq!(status, 201, "{m}");
        ids.push(m["id"].as_str().unwrap().to_string());
    }
    app.stop().await;

    // Two bad records, written through the store's test hook: bytes that
    // are not JSON, and the shape an old bug left (a threshold of null).
    {
        let store = SledStore::open(&dir).unwrap();
        store
            .put_raw_for_tests("missions", "m900", b"{\"id\": \"m900\", \"na")
            .unwrap();
        let null_threshold = json!({
            "id": "m901", "name": "broken", "sources": ["gravel"],
            "indices": {"slip": {"lambda_threshold": null, "learning": "marginal"}},
            "features": ["pitch_deg"], "seed": 0
        });
        store
            .put_raw_for_tests("missions", "m901", null_threshold.to_string().as_bytes())
            .unwrap();
    }

    let mut app = spawn_app(dir.clone(), false).await;
    let (status, listed) = app.get("/v1/missions").await;
    assert_eq!(status, 200, "{listed}");
    let listed: Vec<&str> = listed
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["id"].as_str().unwrap())
        .collect();
    assert_eq!(listed, ids, "every decodable mission is served");
    for id in &ids {
        let (status, m) = app.get(&format!("/v1/missions/{id}")).await;
        assert_eq!((status, m["id"].as_str()), (200, Some(id.as_str())), "{m}");
    }
    let (status, _) = app.get("/v1/missions/m901").await;
    assert_eq!(
        status, 500,
        "a quarantined mission is not served as if it were whole"
    );

    let client = &app.client;
    let ready: Value = client
        .get(format!("{}/readyz", app.ops_base()))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(ready["status"], "degraded", "{ready}");
    let keys: Vec<&str> = ready["quarantined"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| q["key"].as_str().unwrap())
        .collect();
    assert_eq!(keys, ["m900", "m901"], "{ready}");
    assert!(
        ready["quarantined"][1]["reason"]
            .as_str()
            .unwrap()
            .contains("null"),
        "{ready}"
    );
    let metrics = client
        .get(format!("{}/metrics", app.ops_base()))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        metrics.contains("travd_store_quarantined_records 2"),
        "{}",
        metrics
            .lines()
            .filter(|l| l.contains("quarantine"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    app.stop().await;
}

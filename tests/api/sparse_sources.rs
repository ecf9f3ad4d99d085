//! Sparse references in the service (method.md §9.4): appends update the
//! posterior without refitting the hyperparameters until the domain has
//! doubled, then it is refitted; missions train on the sparse source and
//! come back from their export after a restart.

use serde_json::json;
use travd::app::Capacity;
use travd::service::ServiceSettings;
use travd_engine::hyper::options::SparseOptions;

use crate::helpers::{fresh_dir, spawn_app_sized, wait_reference};

fn sparse_everywhere() -> Capacity {
    Capacity {
        settings: ServiceSettings {
            sparse: SparseOptions {
                threshold: 50,
                inducing: 32,
                ..SparseOptions::default()
            },
            ..ServiceSettings::default()
        },
        cache_bytes: 0,
    }
}

fn rows(n: usize, from: f64) -> serde_json::Value {
    let samples: Vec<_> = (0..n)
        .map(|i| {
            let pitch = from + 25.0 * i as f64 / n as f64;
            json!({"pitch_deg": pitch, "slip": 0.02 * pitch + 0.01 * (i % 7) as f64})
        })
        .collect();
    json!({ "samples": samples })
}

#[tokio::test]
async fn appends_update_a_sparse_reference_until_it_doubles_then_refit() {
    let dir = fresh_dir("sparse-sources");
    let mut app = spawn_app_sized(dir.clone(), true, vec![], sparse_everywhere()).await;
    let first = wait_reference(&app, "gravel", "slip").await;
    let model = &first["model"];
    assert_eq!(model["sparse_basis"], 32, "{first}");
    let n = model["n_training"].as_u64().unwrap() as usize;

    // A few more samples: same hyperparameters, more samples summarised.
    let (status, _) = app.post("/v1/domains/gravel/samples", &rows(5, 1.1)).await;
    assert_eq!(status, 200);
    let updated = wait_reference(&app, "gravel", "slip").await;
    assert!(updated["data_version"].as_u64() > first["data_version"].as_u64());
    assert_eq!(updated["model"]["n_training"], n + 5);
    assert_eq!(
        updated["model"]["hyperparameters"],
        model["hyperparameters"]
    );
    assert_eq!(updated["model"]["noise_variance"], model["noise_variance"]);
    assert_ne!(
        updated["model"]["log_marginal_likelihood"],
        model["log_marginal_likelihood"]
    );

    // A mission on it trains, and after a restart answers the same.
    let (status, m) = app
        .post(
            "/v1/missions",
            &json!({"name": "s", "sources": ["gravel", "bedrock"], "indices": {"slip": {}}, "seed": 3}),
        )
        .await;
    assert_eq!(status, 201);
    let id = m["id"].as_str().unwrap().to_string();
    let target = json!({"samples": (0..12).map(|i| json!({"pitch_deg": 0.4 * i as f64, "slip": 0.03 * i as f64})).collect::<Vec<_>>()});
    assert_eq!(
        app.post(&format!("/v1/missions/{id}/samples"), &target)
            .await
            .0,
        200
    );
    app.wait_ready(&id, "slip", 1).await;
    let query = json!({"index": "slip", "x": [[3.0], [18.0]]});
    let (_, before) = app
        .post(&format!("/v1/missions/{id}/predict"), &query)
        .await;
    app.stop().await;
    let mut app = spawn_app_sized(dir.clone(), false, vec![], sparse_everywhere()).await;
    let (status, after) = app
        .post(&format!("/v1/missions/{id}/predict"), &query)
        .await;
    assert_eq!(status, 200, "{after}");
    assert_eq!(after["points"], before["points"]);

    // Past twice the samples the hyperparameters were fitted on: a refit.
    let (status, _) = app
        .post("/v1/domains/gravel/samples", &rows(n + 10, 0.3))
        .await;
    assert_eq!(status, 200);
    let refit = wait_reference(&app, "gravel", "slip").await;
    assert_eq!(refit["model"]["n_training"], 2 * n + 15);
    assert_ne!(refit["model"]["hyperparameters"], model["hyperparameters"]);
    app.stop().await;
}

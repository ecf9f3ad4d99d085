//! Ingest: all or nothing, clear errors, durable across a restart.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use serde_json::json;
use travd_test_support::pages::{assert_whole_page, last_page_query};

use crate::helpers::{TestApp, fresh_dir, spawn_app};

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

/// A mission `name` of one source, `flat`, modelling slip: the tests that
/// use it post samples without slip, so its model stays untrained and the
/// test is of samples, not of training. Its id.
async fn untrained_mission(app: &TestApp, name: &str) -> String {
    app.create_domain("flat").await;
    let flat = json!({"pitch_deg": 2.0, "slip": 0.1, "power_w": 20.0});
    let (status, v) = app
        .post(
            "/v1/domains/flat/samples",
            &json!({"samples": [flat, flat]}),
        )
        .await;
    assert_eq!(status, 200, "{v}");
    let (status, m) = app
        .post(
            "/v1/missions",
            &json!({"name": name, "sources": ["flat"], "indices": {"slip": {}}}),
        )
        .await;
    assert_eq!(status, 201, "{m}");
    m["id"].as_str().unwrap().to_string()
}

#[tokio::test]
async fn a_missions_samples_stream_as_csv_across_pages() {
    let dir = fresh_dir("csv-export");
    let mut app = spawn_app(dir.clone(), false).await;
    let id = untrained_mission(&app, "long").await;
    // More rows than one page of the export holds.
    let n = travd::service::MAX_SAMPLE_PAGE + 7;
    let mut csv = String::from("pitch_deg,power_w\n");
    for i in 0..n {
        csv.push_str(&format!("{},{}\n", i % 30, 20 + i % 97));
    }
    let (status, v) = app
        .post_csv(&format!("/v1/missions/{id}/samples"), &csv)
        .await;
    assert_eq!((status, v["total"].as_u64()), (200, Some(n as u64)), "{v}");

    let export = |query: String| {
        let url = format!("{}/v1/missions/{id}/samples{query}", app.base);
        let client = app.client.clone();
        async move {
            let r = client
                .get(url)
                .header("accept", "text/csv")
                .send()
                .await
                .expect("request");
            assert_eq!(r.status().as_u16(), 200);
            r.text().await.expect("text")
        }
    };
    let all = export(String::new()).await;
    assert_eq!(all.matches("pitch_deg").count(), 1, "one header");
    let rows = travd::samples::csv::parse_samples(&all).expect("the export parses");
    assert_eq!(rows.len(), n);
    for (i, s) in rows.iter().enumerate() {
        assert_eq!(s.pitch_deg, (i % 30) as f64);
        assert_eq!(s.power_w, Some((20 + i % 97) as f64));
    }
    // After a cursor, the rest of the samples only.
    let (_, page) = app.get(&format!("/v1/missions/{id}/samples?limit=5")).await;
    let cursor = page["next"].as_u64().expect("a cursor");
    let rest = export(format!("?after={cursor}")).await;
    let rest = travd::samples::csv::parse_samples(&rest).expect("parses");
    assert_eq!(rest.len(), n - 5);
    assert_eq!(rest[0].pitch_deg, 5.0);
    let (status, _) = app.get("/v1/missions/nowhere/samples").await;
    assert_eq!(status, 404);
    app.stop().await;
}

/// A last page read while batches land describes one state of the
/// mission: its samples run up to its total, and it has a `next` exactly
/// when samples lie beyond it.
#[tokio::test]
async fn last_pages_read_during_appends_are_never_torn() {
    let dir = fresh_dir("torn-pages");
    let mut app = spawn_app(dir.clone(), false).await;
    let id = untrained_mission(&app, "busy").await;
    let samples_url = format!("{}/v1/missions/{id}/samples", app.base);
    let appending = Arc::new(AtomicBool::new(true));
    let appender = {
        let (client, url, appending) = (app.client.clone(), samples_url.clone(), appending.clone());
        tokio::spawn(async move {
            let batch: Vec<_> = (0..5)
                .map(|i| json!({"pitch_deg": i as f64, "power_w": 20.0}))
                .collect();
            let mut batches = 0;
            while appending.load(Ordering::Relaxed) {
                let r = client
                    .post(&url)
                    .json(&json!({"samples": batch}))
                    .send()
                    .await
                    .expect("append");
                assert_eq!(r.status().as_u16(), 200);
                batches += 1;
            }
            batches
        })
    };
    let limit = 1000;
    let mut last_total = 0u64;
    for _ in 0..1000 {
        // Just before the end as last seen: the page that appends extend.
        let (query, after) = last_page_query(last_total, limit);
        let page: serde_json::Value = app
            .client
            .get(format!("{samples_url}{query}"))
            .send()
            .await
            .expect("page")
            .json()
            .await
            .expect("json");
        last_total = assert_whole_page(&page, after, limit, last_total);
    }
    appending.store(false, Ordering::Relaxed);
    let batches = appender.await.expect("the appender");
    assert!(batches > 10, "{batches} batches landed during the reads");
    app.stop().await;
}

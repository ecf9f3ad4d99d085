//! Spawning the app and talking to it.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use serde_json::Value;
use travd::app::{RunningApp, ServeConfig, start};

/// A running app with its store directory and a client.
pub struct TestApp {
    pub app: Option<RunningApp>,
    pub base: String,
    pub client: reqwest::Client,
}

/// A fresh, unique store directory.
pub fn fresh_dir(tag: &str) -> PathBuf {
    static COUNTER: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("travd-api-{tag}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Starts the app on an ephemeral port over `data_dir`.
pub async fn spawn_app(data_dir: PathBuf, demo: bool) -> TestApp {
    let config = ServeConfig {
        data_dir,
        http: "127.0.0.1:0".parse().unwrap(),
        grpc: "127.0.0.1:0".parse().unwrap(),
        demo,
        training_jobs: 2,
    };
    let app = start(&config).await.expect("app starts");
    let base = format!("http://{}", app.http);
    TestApp {
        app: Some(app),
        base,
        client: reqwest::Client::new(),
    }
}

impl TestApp {
    pub async fn get(&self, path: &str) -> (u16, Value) {
        let r = self
            .client
            .get(format!("{}{path}", self.base))
            .send()
            .await
            .expect("request");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    pub async fn post(&self, path: &str, body: &Value) -> (u16, Value) {
        let r = self
            .client
            .post(format!("{}{path}", self.base))
            .json(body)
            .send()
            .await
            .expect("request");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    pub async fn post_csv(&self, path: &str, csv: &str) -> (u16, Value) {
        let r = self
            .client
            .post(format!("{}{path}", self.base))
            .header("content-type", "text/csv")
            .body(csv.to_string())
            .send()
            .await
            .expect("request");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// Polls a mission model until it is ready (or fails the test).
    pub async fn wait_ready(&self, mission: &str, index: &str, min_version: u64) -> Value {
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let (status, v) = self
                .get(&format!(
                    "/v1/missions/{mission}/models/{index}?with_data=true"
                ))
                .await;
            assert_eq!(status, 200, "{v}");
            if v["status"] == "ready" && v["version"].as_u64().unwrap() >= min_version {
                return v;
            }
            assert!(v["status"] != "failed", "training failed: {v}");
            assert!(Instant::now() < deadline, "model never became ready: {v}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    pub async fn stop(&mut self) {
        if let Some(app) = self.app.take() {
            app.stop().await.expect("clean stop");
        }
    }
}

/// Rows of the demo library's `domain` below `max_pitch`, as JSON samples.
pub fn demo_rows(domain: &str, max_pitch: f64) -> Vec<Value> {
    let samples = travd::samples::csv::parse_samples(travd::app::DEMO_LIBRARY).unwrap();
    samples
        .into_iter()
        .filter(|s| s.domain == domain && !s.anchor && s.pitch_deg < max_pitch)
        .map(|s| serde_json::to_value(s).unwrap())
        .collect()
}

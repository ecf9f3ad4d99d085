//! Planning and advice benchmark (not a test): what a plan and a
//! sampling suggestion cost, measured from outside as a user would.
//!
//! It starts the release `travd serve --demo` as its own process, trains
//! a mission on the demo library (the README tour's: four sources, the
//! gentle rough-sand samples), stores generated crater maps of 128 x 128,
//! 256 x 256 and 1024 x 1024 cells (a rim with a gap, on 2 m cells; the
//! largest on 0.5 m cells, the same crater) and times plans across each
//! from outside the rim to its floor: the first (every layer computed),
//! then `TRAVD_BENCH_PLANS` more (default 3), each with its budget and
//! the paths judged; then, per map, the time of its P(unsafe) layer for
//! all eight headings, first (computed) and again (from the layer cache),
//! fetched as a GeoTIFF. First of all it times `TRAVD_BENCH_ADVICE`
//! (default 20) suggestions on the trained mission, for 100 candidate
//! slopes (0 to 9.9 degrees every 0.1) and the default inputs of interest,
//! one suggestion and a batch of five. Prints Markdown tables.
//!
//! `cargo bench --bench planning`.

use std::time::{Duration, Instant};

use serde_json::{Value, json};
use travd_test_support::server::{Server, json_of};

fn env_count(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() {
    travd::api::tls::install_default_provider();
    let runtime = tokio::runtime::Runtime::new().expect("a runtime");
    runtime.block_on(bench());
}

/// A crater of `side` cells of `cell` m: a rim 7 m high at 0.3 of the
/// side from the centre with a gap to the south-east, a floor 3 m down.
fn crater(side: usize, cell: f64) -> Value {
    let centre = (side as f64 - 1.0) / 2.0;
    let extent = side as f64 * cell;
    let elevation: Vec<Vec<f64>> = (0..side)
        .map(|r| {
            (0..side)
                .map(|c| {
                    let (dy, dx) = (r as f64 - centre, c as f64 - centre);
                    let d = dx.hypot(dy) * cell / extent;
                    let angle = dy.atan2(dx);
                    let gap = (-((angle - std::f64::consts::FRAC_PI_4) / 0.3).powi(2)).exp();
                    let rim = 7.0 * (-((d - 0.3) / 0.05).powi(2)).exp() * (1.0 - 0.9 * gap);
                    let floor = -3.0 / (1.0 + ((d - 0.25) / 0.02).exp());
                    ((rim + floor) * 1000.0).round() / 1000.0
                })
                .collect()
        })
        .collect();
    json!({"origin_x": 0.0, "origin_y": extent, "cell_size_m": cell, "elevation_m": elevation})
}

async fn trained_mission(server: &Server, client: &reqwest::Client) -> String {
    let created = json_of(
        client
            .post(format!("{}/v1/missions", server.base))
            .json(&json!({
        "name": "planning bench", "sources": ["compacted_sand", "small_rocks", "gravel", "bedrock"],
        "seed": 1})),
    )
    .await;
    let id = created["id"].as_str().expect("a mission id").to_string();
    let rows: Vec<Value> = travd::samples::csv::parse_samples(travd::app::DEMO_LIBRARY)
        .expect("the demo library")
        .into_iter()
        .filter(|s| s.domain == "rough_sand" && !s.anchor && s.pitch_deg < 5.0)
        .map(|s| json!({"pitch_deg": s.pitch_deg, "slip": s.slip, "power_w": s.power_w}))
        .collect();
    let stored = json_of(
        client
            .post(format!("{}/v1/missions/{id}/samples", server.base))
            .json(&json!({ "samples": rows })),
    )
    .await;
    assert!(stored["total"].as_u64() > Some(10), "{stored}");
    for index in ["slip", "power"] {
        let model = format!("{}/v1/missions/{id}/models/{index}", server.base);
        let deadline = Instant::now() + Duration::from_secs(300);
        while json_of(client.get(&model)).await["version"].as_u64() < Some(1) {
            assert!(Instant::now() < deadline, "a model within 5 minutes");
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }
    id
}

/// Times `runs` suggestions for 100 candidates, one and five at a time.
async fn advice(server: &Server, client: &reqwest::Client, id: &str, runs: usize) {
    let url = format!("{}/v1/missions/{id}/next-samples", server.base);
    println!("| suggestions | candidates | median | p90 | max | first pick (deg) |");
    println!("|---|---|---|---|---|---|");
    for count in [1, 5] {
        let body = json!({"index": "slip", "count": count,
            "candidate_slopes": {"from": 0.0, "to": 9.9, "step": 0.1}});
        let mut times = Vec::new();
        let mut last = Value::Null;
        for _ in 0..=runs {
            let started = Instant::now();
            last = json_of(client.post(&url).json(&body)).await;
            times.push(started.elapsed().as_secs_f64() * 1e3);
        }
        assert_eq!(last["candidates"], 100, "{last}");
        // The first request warms the connection and the model's caches.
        let mut timed = times.split_off(1);
        timed.sort_by(f64::total_cmp);
        let at = |q: f64| timed[((timed.len() - 1) as f64 * q).round() as usize];
        println!(
            "| {count} | 100 | {:.1} ms | {:.1} ms | {:.1} ms | {} |",
            at(0.5),
            at(0.9),
            at(1.0),
            last["suggestions"][0]["x"][0]
        );
    }
    println!();
}

async fn bench() {
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(600))
        .build()
        .expect("a client");
    let mut server = Server::start_fresh("planning-bench", &["--demo"]);
    server.wait_up(&client).await;
    let id = trained_mission(&server, &client).await;
    advice(&server, &client, &id, env_count("TRAVD_BENCH_ADVICE", 20)).await;
    let plans = env_count("TRAVD_BENCH_PLANS", 3);
    let mut layer_rows = Vec::new();
    println!(
        "| map | cells | first plan | later plans (each) | paths judged | legs | P(unsafe) | within budget |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (side, cell) in [(128, 2.0), (256, 2.0), (1024, 0.5)] {
        let name = format!("crater-{side}");
        let stored = client
            .put(format!("{}/v1/maps/{name}", server.base))
            .json(&crater(side, cell))
            .send()
            .await
            .expect("PUT answers");
        assert!(stored.status().is_success(), "{}", stored.status());
        let extent = side as f64 * cell;
        let body = json!({"map": name, "start": [0.05 * extent, 0.5 * extent],
            "goal": [0.5 * extent, 0.5 * extent], "speed_m_s": 0.05,
            "y_threshold": 0.3, "max_p_unsafe": 0.05});
        let url = format!("{}/v1/missions/{id}/plan", server.base);
        let mut times = Vec::new();
        let mut last = Value::Null;
        for _ in 0..=plans {
            let started = Instant::now();
            let answer = client
                .post(&url)
                .json(&body)
                .send()
                .await
                .expect("plan answers");
            let status = answer.status();
            last = answer.json().await.expect("a JSON answer");
            assert!(status.is_success(), "{status}: {last}");
            times.push(started.elapsed());
        }
        let later: Vec<f64> = times[1..].iter().map(Duration::as_secs_f64).collect();
        let mean = later.iter().sum::<f64>() / later.len().max(1) as f64;
        println!(
            "| {name} | {side} x {side} of {cell} m | {:.2} s | {:.2} s | {} | {} | {:.3} | {} |",
            times[0].as_secs_f64(),
            mean,
            last["front"].as_array().map_or(0, Vec::len),
            last["segments"].as_array().map_or(0, Vec::len),
            last["evaluation"]["p_risk"].as_f64().unwrap_or(f64::NAN),
            last["within_budget"]
        );
        layer_rows.push(layer_times(&server, &client, &id, &name, side).await);
    }
    println!();
    println!("| map | layer (8 headings) computed | again, cached | GeoTIFF bytes |");
    println!("|---|---|---|---|");
    for row in layer_rows {
        println!("{row}");
    }
    server.terminate(Duration::from_secs(30));
}

/// One row of the layer table: a map's P(unsafe) layer, computed and then
/// from the cache (plans price their moves without the layer cache, so
/// the first request computes it).
async fn layer_times(
    server: &Server,
    client: &reqwest::Client,
    id: &str,
    name: &str,
    side: usize,
) -> String {
    let url = format!(
        "{}/v1/missions/{id}/maps/{name}/layers/p_unsafe?y_threshold=0.35&format=geotiff",
        server.base
    );
    let mut times = Vec::new();
    let mut bytes = 0;
    for _ in 0..2 {
        let started = Instant::now();
        let answer = client.get(&url).send().await.expect("the layer answers");
        assert!(answer.status().is_success(), "{}", answer.status());
        bytes = answer.bytes().await.expect("the layer's bytes").len();
        times.push(started.elapsed().as_secs_f64());
    }
    format!(
        "| {name} | {:.2} s | {:.3} s | {bytes} ({side} x {side} f32) |",
        times[0], times[1]
    )
}

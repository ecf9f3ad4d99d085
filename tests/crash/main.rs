//! Crash safety of the real binary: a rover posts samples while the server
//! is killed with SIGKILL at seeded random moments, some of them right
//! after a source domain changed (so reference refits and retraining are
//! running). After every restart the store opens, every acknowledged batch
//! is present exactly once, no batch is half stored, and the model comes
//! back. With `TRAVD_CRASH_STORE` naming a PostgreSQL database (as
//! tests/postgres/run.sh does) the same kill loop runs on that store.
//! `full_disk`: the embedded store on a disk that fills.

mod full_disk;

use travd_test_support::server;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use server::{Server, json_of};
use travd_test_support::scratch::ScratchDir;

use serde_json::{Value, json};

/// Kills on sled; `TRAVD_CRASH_KILLS` may set another count (the
/// PostgreSQL run takes fewer: the database, not the loop, is what it adds).
const KILLS: usize = 20;

fn kills() -> usize {
    std::env::var("TRAVD_CRASH_KILLS")
        .ok()
        .and_then(|k| k.parse().ok())
        .unwrap_or(KILLS)
}
const BATCH: usize = 5;

fn start(dir: &Path, demo: bool) -> Server {
    let store = std::env::var("TRAVD_CRASH_STORE").ok();
    let mut extra = vec!["--training-jobs", "2"];
    if let Some(url) = &store {
        extra.extend(["--store", url.as_str()]);
    }
    if demo {
        extra.push("--demo");
    }
    Server::start(dir, &extra)
}

/// Batch id -> how many of its samples the store holds.
async fn stored_batches(
    client: &reqwest::Client,
    base: &str,
    mission: &str,
) -> BTreeMap<u64, usize> {
    let mut out = BTreeMap::new();
    let mut after: Option<u64> = None;
    loop {
        let cursor = after.map(|c| format!("&after={c}")).unwrap_or_default();
        let v: Value = client
            .get(format!(
                "{base}/v1/missions/{mission}/samples?limit=10000{cursor}"
            ))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        for s in v["samples"].as_array().unwrap() {
            let id: u64 = s["rover"]
                .as_str()
                .unwrap()
                .split('-')
                .next()
                .unwrap()
                .parse()
                .unwrap();
            *out.entry(id).or_insert(0) += 1;
        }
        match v["next"].as_u64() {
            Some(next) => after = Some(next),
            None => break,
        }
    }
    out
}

/// Every acknowledged batch is stored whole, and no batch is half stored.
fn assert_each_once(stored: &BTreeMap<u64, usize>, acknowledged: &[u64], when: &str) {
    for id in acknowledged {
        assert_eq!(
            stored.get(id),
            Some(&BATCH),
            "{when}: acknowledged batch {id} lost or duplicated"
        );
    }
    for (id, n) in stored {
        assert_eq!(*n, BATCH, "{when}: batch {id} half stored");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn acknowledged_samples_survive_sigkill_exactly_once() {
    let dir = ScratchDir::new("crash");
    travd::api::tls::install_default_provider();
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(10))
        .build()
        .unwrap();
    let mut server = start(&dir, true);
    server.wait_up(&client).await;
    let m: Value = client
        .post(format!("{}/v1/missions", server.base))
        .json(&json!({"name": "crash", "sources": ["gravel", "bedrock", "rough_sand"], "indices": {"slip": {}}}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let mission = m["id"].as_str().unwrap().to_string();
    let mut acknowledged: Vec<u64> = Vec::new();
    let mut next_batch = 0u64;
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    let kills = kills();
    for kill in 0..kills {
        if kill > 0 {
            server = start(&dir, false);
            server.wait_up(&client).await;
            let stored = stored_batches(&client, &server.base, &mission).await;
            assert_each_once(&stored, &acknowledged, &format!("after kill {kill}"));
            // Batches in flight at the kill that made it are acknowledged now.
            acknowledged = stored.keys().copied().collect();
        }
        if kill % 2 == 1 {
            // A source changes: refits and retraining run during the kill.
            let rows: Vec<Value> = (0..40)
                .map(|i| json!({"pitch_deg": (i as f64) * 0.6 + kill as f64 * 0.01, "slip": 0.01 * i as f64}))
                .collect();
            let r = client
                .post(format!("{}/v1/domains/gravel/samples", server.base))
                .json(&json!({"samples": rows}))
                .send()
                .await
                .unwrap();
            assert!(r.status().is_success());
        }
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        let kill_after = Duration::from_millis(50 + rng % 400);
        let started = Instant::now();
        let poster = {
            let client = client.clone();
            let base = server.base.clone();
            let mission = mission.clone();
            let first = next_batch;
            tokio::spawn(async move {
                let mut acked = Vec::new();
                for b in first.. {
                    let rows: Vec<Value> = (0..BATCH)
                        .map(|j| {
                            let pitch = ((b * 7 + j as u64) % 50) as f64 / 10.0;
                            json!({"pitch_deg": pitch, "slip": 0.02 + pitch * 0.03 + (b % 89) as f64 * 1e-4, "rover": format!("{b}-{j}")})
                        })
                        .collect();
                    let r = client
                        .post(format!("{base}/v1/missions/{mission}/samples"))
                        .json(&json!({"samples": rows}))
                        .send()
                        .await;
                    match r {
                        Ok(r) if r.status().is_success() => acked.push(b),
                        _ => return (acked, b + 1),
                    }
                    // A rover's pace, not a flood.
                    tokio::time::sleep(Duration::from_millis(15)).await;
                }
                unreachable!()
            })
        };
        tokio::time::sleep(kill_after.saturating_sub(started.elapsed())).await;
        server.child.kill().expect("SIGKILL");
        server.child.wait().unwrap();
        let (acked, next) = poster.await.unwrap();
        acknowledged.extend(acked);
        next_batch = next;
    }
    // Last restart: everything acknowledged is there and the model is back.
    let mut server = start(&dir, false);
    server.wait_up(&client).await;
    let stored = stored_batches(&client, &server.base, &mission).await;
    assert_each_once(&stored, &acknowledged, "at the end");
    assert!(
        acknowledged.len() >= kills,
        "only {} batches acknowledged",
        acknowledged.len()
    );
    let total: usize = stored.values().sum();
    eprintln!(
        "crash: {kills} SIGKILLs, {} batches acknowledged, {} stored ({total} samples), none lost, none twice",
        acknowledged.len(),
        stored.len()
    );
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let v =
            json_of(client.get(format!("{}/v1/missions/{mission}/models/slip", server.base))).await;
        if v["status"] == "ready" && v["trained_on"].as_u64() == Some(total as u64) {
            break;
        }
        assert!(Instant::now() < deadline, "model never came back: {v}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}

//! The embedded store on a disk that fills: writes are refused with 507
//! and nothing acknowledged is lost, reads go on, readiness and the
//! metrics say so, and writes are taken again once space returns. The disk
//! is a small tmpfs of its own that tests/crash/full_disk.sh mounts and
//! names in `TRAVD_TEST_SMALL_DISK`.

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use travd_test_support::server::{Server, json_of};

const BATCH: usize = 50;

fn batch(b: usize) -> Value {
    let rows: Vec<Value> = (0..BATCH)
        .map(|j| {
            let pitch = ((b * 7 + j) % 50) as f64 / 10.0;
            json!({"pitch_deg": pitch, "slip": 0.03 + pitch * 0.025,
                   "rover": format!("{b}-{j}-{}", "x".repeat(40))})
        })
        .collect();
    json!({"samples": rows})
}

/// Grows `filler` until the disk holds no more.
fn fill(filler: &std::path::Path) {
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(filler)
        .unwrap();
    let chunk = vec![0u8; 1 << 12];
    while file.write_all(&chunk).is_ok() {}
}

/// A batch under its key: the status and Retry-After.
async fn post(
    client: &reqwest::Client,
    base: &str,
    mission: &str,
    b: usize,
) -> (u16, Option<String>) {
    let r = client
        .post(format!("{base}/v1/missions/{mission}/samples"))
        .header("Idempotency-Key", format!("rover/{b}"))
        .json(&batch(b))
        .send()
        .await
        .unwrap();
    let retry = r
        .headers()
        .get("retry-after")
        .map(|v| v.to_str().unwrap().to_string());
    (r.status().as_u16(), retry)
}

/// Polls `/readyz` until its `store` is `wanted`; the answer.
async fn until_store(client: &reqwest::Client, server: &Server, wanted: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let ready = json_of(client.get(format!("{}/readyz", server.ops))).await;
        if ready["store"] == wanted {
            return ready;
        }
        assert!(
            Instant::now() < deadline,
            "the store never became {wanted}: {ready}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs a small disk of its own: tests/crash/full_disk.sh"]
async fn a_full_disk_refuses_writes_loses_nothing_acknowledged_and_recovers() {
    travd::api::tls::install_default_provider();
    let disk = PathBuf::from(
        std::env::var("TRAVD_TEST_SMALL_DISK")
            .expect("TRAVD_TEST_SMALL_DISK names a small tmpfs: tests/crash/full_disk.sh sets it"),
    );
    let store = disk.join("store");
    // The log is kept off the small disk, so that it tells what happened.
    let log = std::env::temp_dir().join(format!("travd-full-disk-{}.log", std::process::id()));
    let client = reqwest::Client::new();
    let mut server =
        Server::start_logging(&store, &["--demo", "--training-jobs", "1"], "warn", &log);
    server.wait_up(&client).await;
    let m = json_of(
        client
            .post(format!("{}/v1/missions", server.base))
            .json(&json!({
        "name": "full disk", "indices": {"slip": {}}, "sources": ["compacted_sand", "gravel"]})),
    )
    .await;
    let mission = m["id"].as_str().unwrap().to_string();
    assert_eq!(post(&client, &server.base, &mission, 0).await.0, 200);
    let deadline = Instant::now() + Duration::from_secs(60);
    while json_of(client.get(format!("{}/v1/missions/{mission}/models/slip", server.base))).await["status"]
        != "ready"
    {
        assert!(Instant::now() < deadline, "no first model");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    // Everything but the store's files goes into a filler (topped up after
    // each write the store still took), then batches until one is refused.
    let filler = disk.join("filler");
    fill(&filler);
    let mut acknowledged = 1;
    let refused = loop {
        let (status, retry) = post(&client, &server.base, &mission, acknowledged).await;
        match status {
            200 => {
                acknowledged += 1;
                fill(&filler);
            }
            507 => {
                assert_eq!(retry.as_deref(), Some("1"), "Retry-After");
                break acknowledged;
            }
            other => panic!("batch {acknowledged} answered {other}"),
        }
        assert!(acknowledged < 10_000, "the disk never filled");
    };
    let ready = until_store(&client, &server, "full").await;
    assert_eq!(ready["status"], "degraded", "{ready}");
    assert!(
        ready["reason"]
            .as_str()
            .is_some_and(|r| r.contains("space")),
        "{ready}"
    );
    assert_eq!(
        server
            .metric(&client, "travd_store_condition{condition=\"full\"}")
            .await,
        Some(1.0)
    );
    // Reads go on; writes stay refused.
    let mission_view = client
        .get(format!("{}/v1/missions/{mission}", server.base))
        .send()
        .await
        .unwrap();
    assert_eq!(mission_view.status(), 200);
    let predicted = client
        .post(format!("{}/v1/missions/{mission}/predict", server.base))
        .json(&json!({"index": "slip", "x": [[5.0]]}))
        .send()
        .await
        .unwrap();
    assert_eq!(predicted.status(), 200, "a prediction on a full disk");
    // A write may still land in space the store already holds; the store
    // stays reported full until there is room again.
    fill(&filler);
    let _ = post(&client, &server.base, &mission, refused).await;
    tokio::time::sleep(Duration::from_secs(1)).await;
    assert_eq!(
        until_store(&client, &server, "full").await["status"],
        "degraded"
    );

    // Space returns: the store takes writes again, the refused batch once.
    std::fs::remove_file(&filler).unwrap();
    let freed = Instant::now();
    until_store(&client, &server, "ready").await;
    let recovered = freed.elapsed();
    assert_eq!(post(&client, &server.base, &mission, refused).await.0, 200);
    assert_eq!(
        post(&client, &server.base, &mission, refused).await.0,
        200,
        "a retry is a replay"
    );
    assert_eq!(
        post(&client, &server.base, &mission, refused + 1).await.0,
        200
    );
    let stored = (refused + 2) * BATCH;
    let page = json_of(client.get(format!(
        "{}/v1/missions/{mission}/samples?limit=1",
        server.base
    )))
    .await;
    assert_eq!(page["total"].as_u64(), Some(stored as u64));
    // And after a restart: nothing acknowledged was lost, nothing doubled.
    assert!(server.terminate(Duration::from_secs(30)).is_some());
    let mut again = Server::start_logging(&store, &["--training-jobs", "1"], "warn", &log);
    again.wait_up(&client).await;
    let page = json_of(client.get(format!(
        "{}/v1/missions/{mission}/samples?limit=1",
        again.base
    )))
    .await;
    assert_eq!(
        page["total"].as_u64(),
        Some(stored as u64),
        "every acknowledged batch, once"
    );
    eprintln!(
        "full disk: batches of {BATCH} taken before the first 507: {refused}; the store \
         reported full and served reads; writes taken again {:.2} s after space was freed; \
         {stored} samples after a restart",
        recovered.as_secs_f64()
    );
    assert!(again.terminate(Duration::from_secs(30)).is_some());
    let _ = std::fs::remove_file(&log);
}

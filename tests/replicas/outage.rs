//! The database stopped for 15 s under two replicas, and a replica started
//! before its database: what clients, probes and live views see, and that
//! nothing acknowledged is lost. The server is stopped and started with
//! the test cluster's own `pg_ctl` (`TRAVD_TEST_PG_CTL`, set by
//! tests/postgres/run.sh).

use std::time::{Duration, Instant};

use serde_json::{Value, json};
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;
use travd_test_support::scratch::ScratchDir;
use travd_test_support::server::{Server, json_of};
use travd_test_support::sse;

use super::{BATCH, batch, fresh_database, post_batch, until_trained_on, watch_on};

/// How long the database is down.
const OUTAGE: Duration = Duration::from_secs(15);

/// Runs the test cluster's `pg_ctl` with `action` (`stop -m fast`, `start`).
fn pg_ctl(action: &str) {
    let ctl = std::env::var("TRAVD_TEST_PG_CTL")
        .expect("TRAVD_TEST_PG_CTL names the cluster's pg_ctl: tests/postgres/run.sh sets it");
    let status = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!("{ctl} {action} >/dev/null"))
        .status()
        .expect("runs pg_ctl");
    assert!(status.success(), "pg_ctl {action}: {status}");
}

/// A batch posted under its key: (status, Retry-After, how long it took).
async fn try_batch(
    client: &reqwest::Client,
    base: &str,
    mission: &str,
    b: usize,
) -> (u16, Option<String>, Duration) {
    let started = Instant::now();
    let r = client
        .post(format!("{base}/v1/missions/{mission}/samples"))
        .header("Idempotency-Key", format!("rover-1/{b}"))
        .json(&batch(b))
        .send()
        .await
        .expect("the server answers");
    let retry = r
        .headers()
        .get("retry-after")
        .map(|v| v.to_str().unwrap().to_string());
    (r.status().as_u16(), retry, started.elapsed())
}

/// What both probes of a replica say now: (`/readyz` status, gRPC health of
/// the server as a whole); each must answer within a second.
async fn probes(client: &reqwest::Client, server: &Server) -> (u16, ServingStatus) {
    let started = Instant::now();
    let ready = client
        .get(format!("{}/readyz", server.ops))
        .timeout(Duration::from_secs(1))
        .send()
        .await
        .expect("/readyz answers within 1 s")
        .status()
        .as_u16();
    let channel = tonic::transport::Endpoint::from_shared(server.grpc.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let health = tokio::time::timeout(
        Duration::from_secs(1),
        HealthClient::new(channel).check(HealthCheckRequest {
            service: String::new(),
        }),
    )
    .await
    .expect("gRPC health answers within 1 s")
    .unwrap()
    .into_inner()
    .status();
    assert!(started.elapsed() < Duration::from_secs(2));
    (ready, health)
}

/// Polls both replicas' probes until `wanted` holds for both; how long it
/// took (at most `limit`).
async fn until_probes(
    client: &reqwest::Client,
    servers: [&Server; 2],
    wanted: (u16, ServingStatus),
    limit: Duration,
) -> Duration {
    let started = Instant::now();
    loop {
        let mut all = true;
        for s in servers {
            all &= probes(client, s).await == wanted;
        }
        if all {
            return started.elapsed();
        }
        assert!(
            started.elapsed() < limit,
            "the probes did not turn to {wanted:?} within {limit:?}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "needs PostgreSQL: tests/postgres/run.sh"]
async fn a_database_down_for_15_s_is_reported_at_once_and_loses_nothing() {
    travd::api::tls::install_default_provider();
    let url = fresh_database("outage").await;
    let (dir_a, dir_b) = (ScratchDir::new("outage-a"), ScratchDir::new("outage-b"));
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(20))
        .build()
        .unwrap();
    let mut a = Server::start(&dir_a, &["--store", &url, "--demo", "--training-jobs", "1"]);
    a.wait_up(&client).await;
    let mut b = Server::start(&dir_b, &["--store", &url, "--training-jobs", "1"]);
    b.wait_up(&client).await;
    let create = |name: &str| {
        json_of(client.post(format!("{}/v1/missions", a.base)).json(&json!({
            "name": name, "indices": {"slip": {}}, "sources": ["compacted_sand", "gravel"]})))
    };
    // `busy` takes the writes; `quiet` is watched on B and written to only
    // at the end, so what its views hear after the outage is the resync.
    let busy = create("busy").await["id"].as_str().unwrap().to_string();
    let quiet = create("quiet").await["id"].as_str().unwrap().to_string();
    let mut acknowledged = 0;
    for k in 0..3 {
        acknowledged = post_batch(&client, &a.base, &busy, k).await;
    }
    let quiet_total = post_batch(&client, &a.base, &quiet, 0).await;
    let mut watch = watch_on(b.grpc.clone(), quiet.clone());
    let mut seen = Vec::new();
    until_trained_on(&mut watch, quiet_total, &mut seen, Duration::from_secs(60)).await;
    let mut events = client
        .get(format!("{}/v1/missions/{quiet}/events", b.base))
        .timeout(Duration::from_secs(600))
        .send()
        .await
        .unwrap();
    let mut buffer = String::new();
    sse::next_event(&mut events, &mut buffer, "ready").await;
    let predict = |server: &Server| {
        client
            .post(format!("{}/v1/missions/{quiet}/predict", server.base))
            .json(&json!({"index": "slip", "x": [[5.0]]}))
            .send()
    };
    let before: Value = predict(&b).await.unwrap().json().await.unwrap();

    pg_ctl("stop -m fast");
    let stopped = Instant::now();
    // Writes are refused at once, on both replicas, with a retry hint.
    for (server, k) in [(&a, 3), (&b, 4)] {
        let (status, retry, took) = try_batch(&client, &server.base, &busy, k).await;
        assert_eq!(status, 503, "a write while the database is down");
        assert_eq!(retry.as_deref(), Some("1"), "Retry-After");
        assert!(took < Duration::from_secs(1), "503 after {took:?}");
    }
    until_probes(
        &client,
        [&a, &b],
        (503, ServingStatus::NotServing),
        Duration::from_secs(2),
    )
    .await;
    let turned = stopped.elapsed();
    assert!(
        turned < Duration::from_secs(2),
        "NOT_SERVING after {turned:?}"
    );
    let ready: Value = json_of(client.get(format!("{}/readyz", b.ops))).await;
    assert_eq!(ready["store"], "unreachable", "{ready}");
    assert!(
        ready["reason"].as_str().is_some_and(|r| !r.is_empty()),
        "{ready}"
    );
    // Reads from memory go on: the model answers as before.
    let during = predict(&b).await.unwrap();
    assert_eq!(
        during.status(),
        200,
        "a prediction while the database is down"
    );
    let during: Value = during.json().await.unwrap();
    assert_eq!(during, before, "the served model is unchanged");
    // A client that retries 503s keeps its batch until the database is back.
    let retried = 3;
    let mut refused = 0;
    while stopped.elapsed() < OUTAGE {
        let (status, _, took) = try_batch(&client, &a.base, &busy, retried).await;
        assert_eq!(status, 503);
        assert!(took < Duration::from_secs(1), "503 after {took:?}");
        refused += 1;
        tokio::time::sleep(Duration::from_millis(500)).await;
    }

    pg_ctl("start");
    let back = Instant::now();
    let recovered = until_probes(
        &client,
        [&a, &b],
        (200, ServingStatus::Serving),
        Duration::from_secs(2),
    )
    .await;
    let (status, _, _) = try_batch(&client, &a.base, &busy, retried).await;
    assert_eq!(
        status, 200,
        "the retried batch is taken once the database is back"
    );
    let (status, _, _) = try_batch(&client, &b.base, &busy, retried + 1).await;
    assert_eq!(status, 200, "B takes writes again");
    let writable = back.elapsed();
    assert!(
        writable < Duration::from_secs(2),
        "writes back after {writable:?}"
    );
    acknowledged += 2 * BATCH;
    for server in [&a, &b] {
        let page = json_of(client.get(format!(
            "{}/v1/missions/{busy}/samples?limit=1",
            server.base
        )))
        .await;
        assert_eq!(
            page["total"].as_u64(),
            Some(acknowledged as u64),
            "every acknowledged batch is there, once"
        );
    }
    // B's listener lost its connection: its live views of the quiet
    // mission are told to read again, and the watch is sent the model
    // anew (the same version: nothing was trained meanwhile).
    sse::next_event(&mut events, &mut buffer, "resync").await;
    let resent = tokio::time::timeout(Duration::from_secs(30), watch.recv())
        .await
        .expect("the watch hears from B after the reconnect")
        .expect("the watch stays open");
    assert_eq!(
        resent.0,
        *seen.last().unwrap(),
        "the current model, sent again"
    );
    let quiet_total = post_batch(&client, &a.base, &quiet, 1).await;
    until_trained_on(&mut watch, quiet_total, &mut seen, Duration::from_secs(60)).await;
    eprintln!(
        "outage: {:.1} s down; both probes NOT_SERVING {:.2} s after the stop and SERVING \
         {:.2} s after the start; writes back {:.2} s after it; {refused} retries refused \
         with 503, {acknowledged} samples acknowledged and all there",
        OUTAGE.as_secs_f64(),
        turned.as_secs_f64(),
        recovered.as_secs_f64(),
        writable.as_secs_f64()
    );
    drop(events);
    for server in [&mut a, &mut b] {
        assert!(server.terminate(Duration::from_secs(30)).is_some());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs PostgreSQL: tests/postgres/run.sh"]
async fn a_replica_started_before_its_database_serves_once_it_is_up() {
    travd::api::tls::install_default_provider();
    let url = fresh_database("early").await;
    let dir = ScratchDir::new("early");
    let client = reqwest::Client::new();
    pg_ctl("stop -m fast");
    let mut early = Server::start(&dir, &["--store", &url, "--demo", "--training-jobs", "1"]);
    tokio::time::sleep(Duration::from_secs(3)).await;
    assert!(
        early.child.try_wait().unwrap().is_none(),
        "the replica waits for its database instead of exiting"
    );
    pg_ctl("start");
    early.wait_up(&client).await;
    let domains = json_of(client.get(format!("{}/v1/domains", early.base))).await;
    assert!(
        domains.as_array().is_some_and(|d| !d.is_empty()),
        "the demo library is served: {domains}"
    );
    assert!(early.terminate(Duration::from_secs(30)).is_some());
}

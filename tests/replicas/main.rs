//! Two replicas on one PostgreSQL database (run by tests/postgres/run.sh,
//! which names a throw-away server in `TRAVD_TEST_POSTGRES`): a rover
//! streams to replica A while a watcher on replica B sees every new model
//! version; A is killed with SIGKILL while it holds the retrain, and B
//! takes the job over and completes it. No acknowledged sample is lost and
//! no version is written twice. `deletion`: a mission deleted while its
//! retrain runs, on the embedded store and on two replicas. `outage`: the
//! database stopped under two replicas, and a replica started before it.
//! `partition`: a replica cut off from the database past its lease, fenced
//! off when it heals. `dump`: pg_dump while a rover streams, restored.
//! `pages`: last sample pages read on one replica while another appends.

use travd_test_support::server;
use travd_test_support::sse;

mod deletion;
mod dump;
mod outage;
mod pages;
mod partition;

use std::time::{Duration, Instant};

use r2d2_postgres::postgres::{Client, NoTls};
use serde_json::{Value, json};
use server::{Server, json_of};
use tokio_stream::StreamExt;
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;
use travd_test_support::scratch::ScratchDir;

const BATCH: usize = 5;

/// A fresh database on the test server, and its URL.
async fn fresh_database(tag: &str) -> String {
    let server = std::env::var("TRAVD_TEST_POSTGRES")
        .expect("TRAVD_TEST_POSTGRES names a server: tests/postgres/run.sh sets it");
    let name = format!("{tag}_{}", std::process::id());
    let admin = server.clone();
    let db = name.clone();
    tokio::task::spawn_blocking(move || {
        let mut client = Client::connect(&admin, NoTls).expect("connects to the test server");
        client
            .batch_execute(&format!("CREATE DATABASE {db}"))
            .expect("creates the test database");
    })
    .await
    .unwrap();
    let (base, _) = server.rsplit_once('/').expect("the URL names a database");
    format!("{base}/{name}")
}

/// Runs a query on the test database on a blocking thread.
async fn query<T: Send + 'static>(
    url: &str,
    f: impl FnOnce(&mut Client) -> T + Send + 'static,
) -> T {
    let url = url.to_string();
    tokio::task::spawn_blocking(move || f(&mut Client::connect(&url, NoTls).unwrap()))
        .await
        .unwrap()
}

/// Batch `b` of a rover on gentle slopes: slip grows with pitch.
fn batch(b: usize) -> Value {
    let rows: Vec<Value> = (0..BATCH)
        .map(|j| {
            let pitch = ((b * 7 + j) % 50) as f64 / 10.0;
            json!({"pitch_deg": pitch, "slip": 0.03 + pitch * 0.025 + (b % 13) as f64 * 1e-4,
                   "rover": format!("{b}-{j}")})
        })
        .collect();
    json!({"samples": rows})
}

async fn post_batch(client: &reqwest::Client, base: &str, mission: &str, b: usize) -> usize {
    let r: Value = client
        .post(format!("{base}/v1/missions/{mission}/samples"))
        .header("Idempotency-Key", format!("rover-1/{b}"))
        .json(&batch(b))
        .send()
        .await
        .unwrap()
        .error_for_status()
        .unwrap()
        .json()
        .await
        .unwrap();
    r["total"].as_u64().unwrap() as usize
}

/// How many samples `mission` holds, as `base` reports it.
async fn sample_total(client: &reqwest::Client, base: &str, mission: &str) -> usize {
    let page = json_of(client.get(format!("{base}/v1/missions/{mission}/samples?limit=1"))).await;
    page["total"].as_u64().expect("a total") as usize
}

/// The versions and sample counts B's watcher reports, as they arrive.
fn watch_on(grpc: String, mission: String) -> tokio::sync::mpsc::UnboundedReceiver<(u64, u64)> {
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
    tokio::spawn(async move {
        let channel = tonic::transport::Endpoint::from_shared(grpc)
            .unwrap()
            .connect()
            .await
            .unwrap();
        let mut watch = MissionsClient::new(channel)
            .watch_model(pb::ModelRequest {
                mission_id: mission,
                index: "slip".into(),
                with_data: false,
            })
            .await
            .unwrap()
            .into_inner();
        while let Some(Ok(model)) = watch.next().await {
            if tx.send((model.version, model.trained_on)).is_err() {
                return;
            }
        }
    });
    rx
}

/// Waits until the watcher reports a model trained on `total` samples;
/// every version seen on the way goes to `seen`.
async fn until_trained_on(
    watch: &mut tokio::sync::mpsc::UnboundedReceiver<(u64, u64)>,
    total: usize,
    seen: &mut Vec<u64>,
    limit: Duration,
) {
    let ok = tokio::time::timeout(limit, async {
        while let Some((version, trained_on)) = watch.recv().await {
            if seen.last() != Some(&version) {
                seen.push(version);
            }
            if trained_on as usize == total {
                return;
            }
        }
        panic!("the watch on replica B ended");
    })
    .await;
    assert!(
        ok.is_ok(),
        "replica B never served a model on {total} samples (saw {seen:?})"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs PostgreSQL: tests/postgres/run.sh"]
async fn a_watcher_on_b_sees_every_version_and_b_finishes_the_job_of_a_killed_a() {
    travd::api::tls::install_default_provider();
    let url = fresh_database("replicas").await;
    let (dir_a, dir_b) = (ScratchDir::new("replica-a"), ScratchDir::new("replica-b"));
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(20))
        .build()
        .unwrap();
    let mut a = Server::start(&dir_a, &["--store", &url, "--demo", "--training-jobs", "1"]);
    a.wait_up(&client).await;
    let mut b = Server::start(&dir_b, &["--store", &url, "--training-jobs", "1"]);
    b.wait_up(&client).await;

    let m = json_of(client.post(format!("{}/v1/missions", a.base)).json(&json!({
        "name": "two replicas", "indices": {"slip": {}},
        "sources": ["compacted_sand", "small_rocks", "gravel", "bedrock"]})))
    .await;
    let mission = m["id"].as_str().unwrap().to_string();
    // B serves the mission A made: both read one library.
    let on_b = client
        .get(format!("{}/v1/missions/{mission}", b.base))
        .send()
        .await
        .unwrap();
    assert!(on_b.status().is_success(), "{}", on_b.status());

    let mut watch = watch_on(b.grpc.clone(), mission.clone());
    // The dashboard's event stream on B, for samples A stores.
    let mut events = client
        .get(format!("{}/v1/missions/{mission}/events", b.base))
        .timeout(Duration::from_secs(600))
        .send()
        .await
        .unwrap();
    let mut buffer = String::new();
    sse::next_event(&mut events, &mut buffer, "ready").await;
    let mut seen: Vec<u64> = Vec::new();
    let mut total = 0;
    let mut next = 0;
    // Each batch to A: B's live view hears of it, and its new version
    // reaches the watcher on B.
    for _ in 0..3 {
        total = post_batch(&client, &a.base, &mission, next).await;
        next += 1;
        let stored = sse::next_event(&mut events, &mut buffer, "samples").await;
        assert_eq!(stored["total"].as_u64(), Some(total as u64), "{stored}");
        until_trained_on(&mut watch, total, &mut seen, Duration::from_secs(60)).await;
    }
    drop(events);
    assert!(seen.len() >= 3, "versions seen on B: {seen:?}");

    // A batch, then SIGKILL to A as soon as it holds the retrain.
    let job = format!("mission/{mission}/slip");
    // A replica holds a job under host/pid/start.
    let a_holds = format!("%/{}/%", a.child.id());
    let mut killed = false;
    for _attempt in 0..10 {
        total = post_batch(&client, &a.base, &mission, next).await;
        next += 1;
        let started = Instant::now();
        while started.elapsed() < Duration::from_secs(5) {
            let (job, a_holds) = (job.clone(), a_holds.clone());
            let held = query(&url, move |c| {
                c.query_opt(
                    "SELECT holder FROM training_jobs WHERE job = $1 AND holder LIKE $2",
                    &[&job, &a_holds],
                )
                .unwrap()
                .is_some()
            })
            .await;
            if held {
                a.child.kill().expect("SIGKILL");
                a.child.wait().unwrap();
                killed = true;
                break;
            }
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
        if killed {
            break;
        }
        // Trained before it could be caught: try again with the next batch.
        until_trained_on(&mut watch, total, &mut seen, Duration::from_secs(60)).await;
    }
    assert!(killed, "replica A was never caught holding the retrain");

    // B takes the job over once A's lease runs out, and completes it.
    until_trained_on(&mut watch, total, &mut seen, Duration::from_secs(90)).await;
    let count =
        json_of(client.get(format!("{}/v1/missions/{mission}/samples?limit=1", b.base))).await;
    assert_eq!(
        count["total"].as_u64(),
        Some(total as u64),
        "acknowledged samples lost"
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let job = job.clone();
        let (requested, done, holder): (i64, i64, Option<String>) = query(&url, move |c| {
            let r = c
                .query_one(
                    "SELECT requested, done, holder FROM training_jobs WHERE job = $1",
                    &[&job],
                )
                .unwrap();
            (r.get(0), r.get(1), r.get(2))
        })
        .await;
        if done == requested && holder.is_none() {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the job is not done: {requested} asked, {done} done, held by {holder:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(
        seen.windows(2).all(|w| w[0] < w[1]),
        "versions go up: {seen:?}"
    );
    let m = mission.clone();
    let (written, highest): (i64, i64) = query(&url, move |c| {
        let r = c
            .query_one(
                "SELECT count(*), max(version) FROM model_versions WHERE mission = $1 AND index = 'slip'",
                &[&m],
            )
            .unwrap();
        (r.get(0), r.get(1))
    })
    .await;
    assert_eq!(written, highest, "every version from 1 up written once");
    assert_eq!(
        Some(&(highest as u64)),
        seen.last(),
        "B serves the newest version"
    );
    eprintln!(
        "replicas: {next} batches ({total} samples) acknowledged by A, A killed holding the retrain, \
         B served versions {seen:?}; {written} versions written, each once"
    );
    // The database gone (dropped under the replica's connections): B says
    // it is not ready, so a balancer sends traffic elsewhere.
    let (admin, db) = (
        std::env::var("TRAVD_TEST_POSTGRES").unwrap(),
        url.rsplit_once('/').unwrap().1.to_string(),
    );
    query(&admin, move |c| {
        c.batch_execute(&format!("DROP DATABASE {db} WITH (FORCE)"))
            .unwrap()
    })
    .await;
    // B's probe of the store finds it gone within a probe interval.
    let dropped = Instant::now();
    let body: Value = loop {
        let ready = client
            .get(format!("{}/readyz", b.ops))
            .send()
            .await
            .unwrap();
        if ready.status() == reqwest::StatusCode::SERVICE_UNAVAILABLE {
            break ready.json().await.unwrap();
        }
        assert!(
            dropped.elapsed() < Duration::from_secs(2),
            "B still ready 2 s after its database was dropped"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert_eq!(body["status"], "unavailable", "{body}");
    // What happened, not the client's bare "db error": the drop first
    // ends the connections (the probe may see one closed under it or the
    // server's FATAL), then there is no such database.
    let reason = body["reason"].as_str().unwrap_or_default();
    assert!(
        reason.contains("FATAL")
            || reason.contains("does not exist")
            || reason.contains("connection closed"),
        "{body}"
    );
    // SIGTERM still stops it cleanly (its connections close off the
    // async runtime).
    assert!(
        b.terminate(Duration::from_secs(30)).is_some(),
        "B did not stop on SIGTERM"
    );
    let status = b.child.wait().unwrap();
    assert!(status.success(), "B stopped with {status}");
}

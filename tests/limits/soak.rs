//! Soak: 64 clients mixing ingest, predict, curve and watch against one
//! server for `TRAVD_SOAK_SECS` (default 60) after a warm-up at the same
//! load: no call fails and memory stays flat over the last 40 s.
//!
//! Flat means no trend but the store's, judged at rest: the clients pause
//! as the last 40 s begin and again at the end, and the heap in use once
//! the server has settled ([`SETTLE`], then the lowest of a few readings
//! of `travd_heap_in_use_bytes`) may grow between the two by what sled
//! keeps in memory for the batches stored meanwhile
//! ([`STORE_BYTES_PER_BATCH`]) plus [`SLACK`] of the level, no more.
//! It prints the smallest leak per query that would have failed it (the
//! margin left divided by the queries answered in the window). Resident memory is printed beside it, not judged:
//! even at rest it holds the pages the allocator's arenas keep, and its
//! settled level moved +0.1% to +17.5% and once -15.7% over the same
//! window. Under load one-second readings swing by +-10% more (training
//! holds tens of MB for a moment).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use reqwest::Method;
use serde_json::json;
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;

use crate::server::Server;
use crate::{grpc_channel, send};

const CLIENTS: usize = 64;
const JUDGED: Duration = Duration::from_secs(40);
/// Each end of the judged window whose mean under load is printed.
const ENDS: usize = 20;
/// Load before the soak's clock starts: the store's structures and the
/// allocator's arenas reach their working size, the mission its [`WINDOW`]
/// samples of training window. After 20 s the level was still rising by
/// 6-9% in the next 40 s (sled's bookkeeping per write, docs/operations.md, "Limits").
const WARM_UP: Duration = Duration::from_secs(60);
/// How long the server is left without calls, once its retrain has ended,
/// before memory is read at rest: a trim runs each second.
const SETTLE: Duration = Duration::from_secs(4);
/// Readings at rest, a second apart, of which the lowest is the level.
const AT_REST_READINGS: usize = 4;
/// The store's page cache in MiB: small, so that it is full by the end of
/// the warm-up and what it holds cannot pass for a trend.
const CACHE_MIB: &str = "4";
/// The mission's training window: 60 samples, so that retrains under load
/// stay short and many versions are published in the window (each a
/// chance to leak). At the default 400 a debug build's retrain takes tens
/// of seconds and its models hold some 100 MB each, a level that is the
/// model's size rather than a trend.
const WINDOW: &str = "60";
/// What sled may keep in memory per batch stored: it holds a record of
/// every page, paged out or not, and appends add pages. heaptrack over
/// 60-s and 170-s soaks put the growth between them in sled's node copies
/// and write buffers (+13.0 MB; travd's own +3.7 MB, mostly answers in
/// flight). Alone, runs grew -1.4 to +1.8 kB per batch; within the CI run
/// (the other suites and a niced build beside it) 2.5, 2.9 and 3.6 kB.
const STORE_BYTES_PER_BATCH: u64 = 4096;
/// Growth allowed beyond the store's, as a fraction of the first level.
const SLACK: f64 = 0.02;
/// Samples per ingest batch and the pause between a client's batches: 16
/// ingest clients each stream like a rover logging at 50 Hz.
const BATCH: usize = 5;
const INGEST_PAUSE: Duration = Duration::from_millis(100);

/// Failures described in full, beyond which only the count goes on.
const DESCRIBED: usize = 5;

#[derive(Default)]
struct Tally {
    ingest: AtomicU64,
    predict: AtomicU64,
    curve: AtomicU64,
    watch: AtomicU64,
    errors: AtomicU64,
    first_errors: std::sync::Mutex<Vec<String>>,
    /// While set, clients make no calls (memory is read at rest).
    paused: std::sync::atomic::AtomicBool,
    /// Once set, clients end their loops.
    stopped: std::sync::atomic::AtomicBool,
}

impl Tally {
    fn count(&self, kind: usize, outcome: Result<(), String>) {
        let (counter, name) = match kind {
            0 => (&self.ingest, "ingest"),
            1 => (&self.predict, "predict"),
            2 => (&self.curve, "curve"),
            _ => (&self.watch, "watch"),
        };
        counter.fetch_add(1, Ordering::Relaxed);
        if let Err(why) = outcome {
            self.errors.fetch_add(1, Ordering::Relaxed);
            let mut first = self.first_errors.lock().unwrap();
            if first.len() < DESCRIBED {
                first.push(format!("{name}: {why}"));
            }
        }
    }
}

fn soak_length() -> Duration {
    let secs = std::env::var("TRAVD_SOAK_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60u64);
    Duration::from_secs(secs.max(JUDGED.as_secs() + 10))
}

/// A demo mission on rough sand whose slip and power models are ready; its
/// id.
async fn ready_mission(server: &Server, client: &reqwest::Client) -> String {
    let (status, mission) = send(
        client,
        Method::POST,
        format!("{}/v1/missions", server.base),
        Some(
            &json!({"name": "soak", "sources": ["compacted_sand", "gravel", "bedrock"], "seed": 1}),
        ),
    )
    .await;
    assert_eq!(status, 201, "{mission}");
    let id = mission["id"].as_str().unwrap().to_string();
    let samples: Vec<_> = (0..12)
        .map(|i| json!({"pitch_deg": f64::from(i) * 0.4, "slip": 0.05 + 0.01 * f64::from(i), "power_w": 90.0 + f64::from(i)}))
        .collect();
    let (status, reply) = send(
        client,
        Method::POST,
        format!("{}/v1/missions/{id}/samples", server.base),
        Some(&json!({"samples": samples})),
    )
    .await;
    assert_eq!(status, 200, "{reply}");
    // The clients ask for slip (predict, watch) and power (curve): a call
    // before an index's first model is a 409, rightly.
    let deadline = Instant::now() + Duration::from_secs(60);
    for index in ["slip", "power"] {
        loop {
            let (_, model) = send(
                client,
                Method::GET,
                format!("{}/v1/missions/{id}/models/{index}", server.base),
                None,
            )
            .await;
            if model["status"] == "ready" {
                break;
            }
            assert!(Instant::now() < deadline, "no {index} model: {model}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
    id
}

/// One client's loop until the soak stops: its kind is `slot % 4`.
async fn client_loop(
    slot: usize,
    server: Arc<Server>,
    mission: String,
    channel: tonic::transport::Channel,
    tally: Arc<Tally>,
) {
    let http = reqwest::Client::new();
    let kind = slot % 4;
    let mut round = 0u64;
    while !tally.stopped.load(Ordering::Relaxed) {
        if tally.paused.load(Ordering::Relaxed) {
            tokio::time::sleep(Duration::from_millis(20)).await;
            continue;
        }
        round += 1;
        let outcome = match kind {
            0 => {
                let samples: Vec<_> = (0..BATCH)
                    .map(|i| {
                        let pitch = ((round as usize * BATCH + i) % 60) as f64 * 0.1;
                        json!({"pitch_deg": pitch, "slip": 0.05 + pitch * 0.02, "power_w": 95.0 + pitch, "rover": format!("r{slot}")})
                    })
                    .collect();
                let status = http
                    .post(format!("{}/v1/missions/{mission}/samples", server.base))
                    .header("idempotency-key", format!("soak-{slot}-{round}"))
                    .json(&json!({"samples": samples}))
                    .send()
                    .await;
                tokio::time::sleep(INGEST_PAUSE).await;
                match status {
                    Ok(reply) if reply.status() == 200 => Ok(()),
                    Ok(reply) => Err(format!(
                        "{} {}",
                        reply.status(),
                        reply.text().await.unwrap_or_default()
                    )),
                    Err(e) => Err(e.to_string()),
                }
            }
            1 => {
                let body =
                    json!({"index": "slip", "x": [[5.0], [12.0], [18.0]], "y_threshold": 0.6});
                let request = http
                    .post(format!("{}/v1/missions/{mission}/predict", server.base))
                    .json(&body);
                answered(request).await
            }
            2 => {
                let url = format!(
                    "{}/v1/missions/{mission}/curve?index=power&from=0&to=30&step=1",
                    server.base
                );
                answered(http.get(url)).await
            }
            _ => watch_once(&channel, &mission).await,
        };
        tally.count(kind, outcome);
    }
}

/// Whether `request` was answered 200 with a whole body; if not, how not.
async fn answered(request: reqwest::RequestBuilder) -> Result<(), String> {
    let reply = request.send().await.map_err(|e| e.to_string())?;
    let status = reply.status();
    let body = reply
        .bytes()
        .await
        .map_err(|e| format!("{status}, body: {e}"))?;
    if status == 200 {
        Ok(())
    } else {
        Err(format!("{status} {}", String::from_utf8_lossy(&body)))
    }
}

/// Opens `WatchModel`, reads the current model, holds the stream a moment
/// (new versions arrive while ingest goes on), then leaves.
async fn watch_once(channel: &tonic::transport::Channel, mission: &str) -> Result<(), String> {
    let mut missions = MissionsClient::new(channel.clone());
    let request = pb::ModelRequest {
        mission_id: mission.to_string(),
        index: "slip".into(),
        with_data: false,
    };
    let reply = missions
        .watch_model(request)
        .await
        .map_err(|s| format!("open: {s}"))?;
    let mut stream = reply.into_inner();
    match stream.message().await {
        Ok(Some(_)) => {}
        Ok(None) => return Err("ended before the current model".into()),
        Err(s) => return Err(format!("first message: {s}")),
    }
    match tokio::time::timeout(Duration::from_millis(500), stream.message()).await {
        Ok(Err(s)) => Err(format!("held: {s}")),
        _ => Ok(()),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn sixty_four_mixed_clients_for_a_minute_no_errors_and_flat_memory() {
    travd::api::tls::install_default_provider();
    let client = reqwest::Client::new();
    let mut server = Server::start_fresh(
        "limits-soak",
        &[
            "--demo",
            "--cache-mib",
            CACHE_MIB,
            "--max-target-samples",
            WINDOW,
        ],
    );
    server.wait_up(&client).await;
    let mission = ready_mission(&server, &client).await;
    let server = Arc::new(server);
    let channel = grpc_channel(&server).await;
    let tally = Arc::new(Tally::default());
    let length = soak_length();
    let clients: Vec<_> = (0..CLIENTS)
        .map(|slot| {
            tokio::spawn(client_loop(
                slot,
                server.clone(),
                mission.clone(),
                channel.clone(),
                tally.clone(),
            ))
        })
        .collect();
    // The judged window's readings, one a second; it begins once the
    // server has settled, however long its retrain took.
    tokio::time::sleep(WARM_UP + length - JUDGED).await;
    tally.paused.store(true, Ordering::Relaxed);
    let settled_first = settled(&server, &mission).await;
    let batches_before = tally.ingest.load(Ordering::Relaxed);
    let queries = |t: &Tally| t.predict.load(Ordering::Relaxed) + t.curve.load(Ordering::Relaxed);
    let queries_before = queries(&tally);
    tally.paused.store(false, Ordering::Relaxed);
    let window = Instant::now();
    let mut judged = Vec::new();
    while window.elapsed() < JUDGED {
        tokio::time::sleep(Duration::from_secs(1)).await;
        judged.push(server.memory_kb().0);
    }
    tally.stopped.store(true, Ordering::Relaxed);
    for task in clients {
        task.await.unwrap();
    }
    let settled_last = settled(&server, &mission).await;
    let batches = tally.ingest.load(Ordering::Relaxed) - batches_before;
    let window_queries = queries(&tally) - queries_before;
    let heap_growth = settled_last.heap_bytes as f64 - settled_first.heap_bytes as f64;
    let allowed =
        (batches * STORE_BYTES_PER_BATCH) as f64 + SLACK * settled_first.heap_bytes as f64;
    let change = |before: u64, after: u64| (after as f64 / before as f64 - 1.0) * 100.0;
    let heap_trend = change(settled_first.heap_bytes, settled_last.heap_bytes);
    let resident_trend = change(settled_first.resident_kb, settled_last.resident_kb);
    let (low, high) = (*judged.iter().min().unwrap(), *judged.iter().max().unwrap());
    let mean = |kb: &[u64]| kb.iter().sum::<u64>() as f64 / kb.len() as f64;
    let first = mean(&judged[..ENDS]);
    let last = mean(&judged[judged.len() - ENDS..]);
    let trend = (last / first - 1.0) * 100.0;
    let load = |c: &AtomicU64| c.load(Ordering::Relaxed);
    eprintln!(
        "soak {} s, {CLIENTS} clients: ingest {} predict {} curve {} watch {} calls, {} errors; \
         at rest before the last {} s and after: heap in use {} -> {} kB ({heap_trend:+.1}%, \
         {:+.0} bytes per batch over {batches} batches; allowed {:.0} kB), \
         resident {} -> {} kB ({resident_trend:+.1}%); resident under load: mean of the \
         window's first {ENDS} s {first:.0} kB, of its last {last:.0} kB ({trend:+.1}%), \
         readings {low}..{high} kB",
        length.as_secs(),
        load(&tally.ingest),
        load(&tally.predict),
        load(&tally.curve),
        load(&tally.watch),
        load(&tally.errors),
        JUDGED.as_secs(),
        settled_first.heap_bytes / 1024,
        settled_last.heap_bytes / 1024,
        heap_growth / batches.max(1) as f64,
        allowed / 1024.0,
        settled_first.resident_kb,
        settled_last.resident_kb,
    );
    eprintln!(
        "the window answered {window_queries} queries: a further leak of {:.0} bytes per query would have failed it",
        (allowed - heap_growth).max(0.0) / window_queries.max(1) as f64
    );
    eprintln!("resident kB per second of the judged window: {judged:?}");
    assert_eq!(
        load(&tally.errors),
        0,
        "first failures: {:?}",
        tally.first_errors.lock().unwrap()
    );
    assert!(load(&tally.ingest) > 0 && load(&tally.watch) > 0);
    assert!(
        heap_growth <= allowed,
        "the heap in use at rest grew {} -> {} bytes ({heap_trend:+.1}%) over the last 40 s, \
         {batches} batches stored: more than {allowed:.0} bytes",
        settled_first.heap_bytes,
        settled_last.heap_bytes,
    );
}

/// Memory once the clients are idle and the server has settled.
struct AtRest {
    /// `travd_heap_in_use_bytes`.
    heap_bytes: u64,
    /// Resident memory.
    resident_kb: u64,
}

/// Memory once the clients are idle and the server has settled: the calls
/// in flight answered, the retrain the last batch asked for done (neither
/// model reports `training`: a retrain under the debug build outlasts any
/// fixed pause) and the heap trimmed (each
/// second). Each figure is the floor of
/// [`AT_REST_READINGS`] readings a second apart: a retrain still finishing
/// lifts one reading by several MB, while anything retained for good lifts
/// the floor too.
async fn settled(server: &Server, mission: &str) -> AtRest {
    let client = reqwest::Client::new();
    let deadline = Instant::now() + Duration::from_secs(120);
    for index in ["slip", "power"] {
        let url = format!("{}/v1/missions/{mission}/models/{index}", server.base);
        loop {
            let (status, model) = send(&client, Method::GET, url.clone(), None).await;
            assert_eq!(status, 200, "{model}");
            if model["status"] != "training" {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "the retrain never ended: {model}"
            );
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }
    tokio::time::sleep(SETTLE).await;
    let mut floor = AtRest {
        heap_bytes: u64::MAX,
        resident_kb: u64::MAX,
    };
    for reading in 0..AT_REST_READINGS {
        if reading > 0 {
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
        let heap = server
            .metric(&client, "travd_heap_in_use_bytes")
            .await
            .expect("the server exports travd_heap_in_use_bytes");
        floor.heap_bytes = floor.heap_bytes.min(heap as u64);
        floor.resident_kb = floor.resident_kb.min(server.memory_kb().0);
    }
    floor
}

//! Soak: 64 clients mixing ingest, predict, curve and watch against one
//! server for `TRAVD_SOAK_SECS` (default 60) after a warm-up at the same
//! load: no call fails and resident memory stays flat over the last 40 s.
//!
//! Flat means no trend: the mean of the last 10 s within 10% of the mean of
//! the window's first 10 s. Training holds tens of MB for a moment and the
//! allocator hands them back within a second, so one-second readings swing
//! around the level; the swing is printed too.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use reqwest::Method;
use serde_json::json;
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;

use crate::server::Server;
use crate::{fresh_dir, grpc_channel, send};

const CLIENTS: usize = 64;
const JUDGED: Duration = Duration::from_secs(40);
/// Each end of the judged window whose mean is compared.
const ENDS: usize = 10;
/// Load before the soak's clock starts: the store's structures and the
/// allocator's arenas reach their working size, the mission its 400
/// samples of training window.
const WARM_UP: Duration = Duration::from_secs(20);
/// Samples per ingest batch and the pause between a client's batches: 16
/// ingest clients each stream like a rover logging at 50 Hz.
const BATCH: usize = 5;
const INGEST_PAUSE: Duration = Duration::from_millis(100);

#[derive(Default)]
struct Tally {
    ingest: AtomicU64,
    predict: AtomicU64,
    curve: AtomicU64,
    watch: AtomicU64,
    errors: AtomicU64,
}

impl Tally {
    fn count(&self, kind: usize, ok: bool) {
        let counter = match kind {
            0 => &self.ingest,
            1 => &self.predict,
            2 => &self.curve,
            _ => &self.watch,
        };
        counter.fetch_add(1, Ordering::Relaxed);
        if !ok {
            self.errors.fetch_add(1, Ordering::Relaxed);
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

/// A demo mission on rough sand whose slip model is ready; its id.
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
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (_, model) = send(
            client,
            Method::GET,
            format!("{}/v1/missions/{id}/models/slip", server.base),
            None,
        )
        .await;
        if model["status"] == "ready" {
            return id;
        }
        assert!(Instant::now() < deadline, "no model: {model}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// One client's loop until `end`: its kind is `slot % 4`.
async fn client_loop(
    slot: usize,
    server: Arc<Server>,
    mission: String,
    channel: tonic::transport::Channel,
    tally: Arc<Tally>,
    end: Instant,
) {
    let http = reqwest::Client::new();
    let kind = slot % 4;
    let mut round = 0u64;
    while Instant::now() < end {
        round += 1;
        let ok = match kind {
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
                    .await
                    .map(|r| r.status().as_u16());
                tokio::time::sleep(INGEST_PAUSE).await;
                matches!(status, Ok(200))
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
        tally.count(kind, ok);
    }
}

/// Whether `request` was answered 200 with a whole body.
async fn answered(request: reqwest::RequestBuilder) -> bool {
    match request.send().await {
        Ok(reply) => reply.status() == 200 && reply.bytes().await.is_ok(),
        Err(_) => false,
    }
}

/// Opens `WatchModel`, reads the current model, holds the stream a moment
/// (new versions arrive while ingest goes on), then leaves.
async fn watch_once(channel: &tonic::transport::Channel, mission: &str) -> bool {
    let mut missions = MissionsClient::new(channel.clone());
    let request = pb::ModelRequest {
        mission_id: mission.to_string(),
        index: "slip".into(),
        with_data: false,
    };
    let Ok(reply) = missions.watch_model(request).await else {
        return false;
    };
    let mut stream = reply.into_inner();
    if !matches!(stream.message().await, Ok(Some(_))) {
        return false;
    }
    let held = tokio::time::timeout(Duration::from_millis(500), stream.message()).await;
    !matches!(held, Ok(Err(_)))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn sixty_four_mixed_clients_for_a_minute_no_errors_and_flat_memory() {
    travd::api::tls::install_default_provider();
    let client = reqwest::Client::new();
    let mut server = Server::start(&fresh_dir("soak"), &["--demo"]);
    server.wait_up(&client).await;
    let mission = ready_mission(&server, &client).await;
    let server = Arc::new(server);
    let channel = grpc_channel(&server).await;
    let tally = Arc::new(Tally::default());
    let length = soak_length();
    let start = Instant::now() + WARM_UP;
    let end = start + length;
    let clients: Vec<_> = (0..CLIENTS)
        .map(|slot| {
            tokio::spawn(client_loop(
                slot,
                server.clone(),
                mission.clone(),
                channel.clone(),
                tally.clone(),
                end,
            ))
        })
        .collect();
    tokio::time::sleep_until(start.into()).await;
    let mut resident = Vec::new();
    while Instant::now() < end {
        tokio::time::sleep(Duration::from_secs(1)).await;
        resident.push((start.elapsed(), server.memory_kb().0));
    }
    for task in clients {
        task.await.unwrap();
    }
    let judged: Vec<u64> = resident
        .iter()
        .filter(|(at, _)| *at + JUDGED >= length)
        .map(|(_, kb)| *kb)
        .collect();
    let (low, high) = (*judged.iter().min().unwrap(), *judged.iter().max().unwrap());
    let mean = |kb: &[u64]| kb.iter().sum::<u64>() as f64 / kb.len() as f64;
    let first = mean(&judged[..ENDS]);
    let last = mean(&judged[judged.len() - ENDS..]);
    let trend = (last / first - 1.0) * 100.0;
    let load = |c: &AtomicU64| c.load(Ordering::Relaxed);
    eprintln!(
        "soak {} s, {CLIENTS} clients: ingest {} predict {} curve {} watch {} calls, {} errors; \
         resident over the last {} s: mean of its first {ENDS} s {first:.0} kB, of its last \
         {last:.0} kB ({trend:+.1}%), readings {low}..{high} kB",
        length.as_secs(),
        load(&tally.ingest),
        load(&tally.predict),
        load(&tally.curve),
        load(&tally.watch),
        load(&tally.errors),
        JUDGED.as_secs(),
    );
    eprintln!(
        "resident kB per second: {:?}",
        resident.iter().map(|r| r.1).collect::<Vec<_>>()
    );
    assert_eq!(load(&tally.errors), 0);
    assert!(load(&tally.ingest) > 0 && load(&tally.watch) > 0);
    assert!(
        trend.abs() <= 10.0,
        "resident memory moved {first:.0} -> {last:.0} kB ({trend:+.1}%) over the last 40 s"
    );
}

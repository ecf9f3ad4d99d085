//! Load benchmark of the running service (not a test): streamed ingest
//! rate over gRPC, sample-to-model latency (a batch's acknowledgement to
//! the model version trained on it being served, four demo sources), and
//! predict latency p50/p99 over REST and gRPC at 1, 16 and 64 concurrent
//! clients, first with nothing else running, then while two missions
//! retrain in the background; and a long mission's sample-to-model at
//! 2,000 samples while 64 REST clients query without pause. Prints
//! Markdown tables.
//!
//! `cargo bench --bench load` (release build; about a minute of load), on
//! a temporary sled store; with `TRAVD_BENCH_STORE=postgres://...` the same
//! scenario on that (empty) PostgreSQL database.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use serde_json::json;
use travd::api::grpc::sample_to;
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;
use travd::app::{DEMO_LIBRARY, ServeConfig, start};
use travd::samples::Sample;
use travd::samples::csv::parse_samples;

const REQUESTS_PER_CLIENT: usize = 200;
const INGEST_SAMPLES: usize = 20_000;
const INGEST_BATCH: usize = 100;
/// The long mission's samples before its timed batches.
const LONG_MISSION_SAMPLES: usize = 2_000;
/// Its timed batches, and the samples in each.
const LONG_MISSION_BATCHES: usize = 10;
const LONG_MISSION_BATCH: usize = 20;
/// Clients querying while it retrains.
const LONG_MISSION_CLIENTS: usize = 64;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i]
}

fn to_pb(s: &Sample) -> pb::Sample {
    pb::Sample {
        rover: "load".into(),
        ..sample_to(s)
    }
}

async fn create(client: &mut MissionsClient<tonic::transport::Channel>, name: &str) -> String {
    client
        .create_mission(pb::CreateMissionRequest {
            name: name.into(),
            sources: None,
            indices: vec![],
            seed: 1,
            features: Vec::new(),
        })
        .await
        .expect("mission created")
        .into_inner()
        .id
}

/// A mission of the paper's four sources (compacted_sand, small_rocks,
/// gravel, bedrock).
async fn create_paper_mission(
    client: &mut MissionsClient<tonic::transport::Channel>,
    name: &str,
) -> String {
    client
        .create_mission(pb::CreateMissionRequest {
            name: name.into(),
            sources: Some(pb::SourceList {
                names: ["compacted_sand", "small_rocks", "gravel", "bedrock"]
                    .map(String::from)
                    .to_vec(),
            }),
            indices: vec![],
            seed: 1,
            features: Vec::new(),
        })
        .await
        .expect("mission created")
        .into_inner()
        .id
}

#[tokio::main]
async fn main() {
    let dir = std::env::temp_dir().join(format!("travd-load-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let store = travd::store::location::StoreLocation::parse(
        std::env::var("TRAVD_BENCH_STORE").ok().as_deref(),
        dir.clone(),
    )
    .expect("TRAVD_BENCH_STORE is a postgres:// URL");
    println!("store: {store}");
    println!();
    let app = start(&ServeConfig {
        store,
        demo: true,
        training: travd::service::training_pool::TrainingPolicy::default(),
        ..ServeConfig::for_tests(dir.clone())
    })
    .await
    .expect("service starts");
    let grpc_url = format!("http://{}", app.grpc);
    let http = format!("http://{}", app.http);
    let channel = tonic::transport::Endpoint::from_shared(grpc_url)
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut client = MissionsClient::new(channel.clone());
    let library = parse_samples(DEMO_LIBRARY).unwrap();

    // The queried mission: rough sand below 5 degrees, all eight sources.
    let queried = create(&mut client, "queried").await;
    let target: Vec<pb::Sample> = library
        .iter()
        .filter(|s| s.domain == "rough_sand" && !s.anchor && s.pitch_deg < 5.0)
        .map(to_pb)
        .collect();
    let target_len = target.len() as u64;
    client
        .append_samples(pb::AppendSamplesRequest {
            batch_id: String::new(),
            mission_id: queried.clone(),
            samples: target,
        })
        .await
        .unwrap();
    travd::api::tls::install_default_provider();
    let http_client = reqwest::Client::new();
    wait_trained(&http_client, &http, &queried, target_len).await;

    // Ingest: one stream of 20,000 samples in messages of 100, each stored
    // durably before the next is read.
    let ingest = create(&mut client, "ingest").await;
    let rows: Vec<pb::Sample> = library
        .iter()
        .filter(|s| !s.anchor && s.domain == "gravel")
        .cycle()
        .take(INGEST_SAMPLES)
        .map(to_pb)
        .collect();
    let messages: Vec<pb::AppendSamplesRequest> = rows
        .chunks(INGEST_BATCH)
        .map(|c| pb::AppendSamplesRequest {
            batch_id: String::new(),
            mission_id: ingest.clone(),
            samples: c.to_vec(),
        })
        .collect();
    let started = Instant::now();
    let reply = client
        .stream_samples(tokio_stream::iter(messages))
        .await
        .unwrap()
        .into_inner();
    let ingest_seconds = started.elapsed().as_secs_f64();
    assert_eq!(reply.total as usize, INGEST_SAMPLES, "no sample lost");
    let ingest_rate = INGEST_SAMPLES as f64 / ingest_seconds;
    let stored = client
        .list_samples(pb::ListSamplesRequest {
            mission_id: ingest.clone(),
            after: None,
            limit: Some(1),
        })
        .await
        .unwrap()
        .into_inner()
        .total;
    assert_eq!(
        stored as usize, INGEST_SAMPLES,
        "every acknowledged sample stored"
    );

    let to_model = sample_to_model(&mut client, &library).await;
    // The idle rows run with no training at all.
    wait_trained(&http_client, &http, &ingest, INGEST_SAMPLES as u64).await;

    println!("| transport | clients | background | requests | p50 (ms) | p99 (ms) | errors |");
    println!("|---|---|---|---|---|---|---|");
    for transport in ["REST", "gRPC"] {
        for clients in [1usize, 16, 64] {
            query_row(
                transport,
                clients,
                "idle",
                &http,
                &queried,
                &http_client,
                &channel,
            )
            .await;
        }
    }

    // Background retraining during the queries: two missions fed samples
    // in small batches, so their models retrain again and again.
    let busy = Arc::new(AtomicBool::new(true));
    let retrain_batches = Arc::new(AtomicU64::new(0));
    let mut feeders = Vec::new();
    for k in 0..2 {
        let mission = create(&mut client, &format!("busy-{k}")).await;
        let mut c = MissionsClient::new(channel.clone());
        let rows: Vec<pb::Sample> = library
            .iter()
            .filter(|s| !s.anchor && s.domain == "loose_sand" && s.pitch_deg < 8.0)
            .map(to_pb)
            .collect();
        let (busy, count) = (busy.clone(), retrain_batches.clone());
        feeders.push(tokio::spawn(async move {
            let mut i = 0;
            while busy.load(Ordering::Relaxed) {
                let chunk: Vec<pb::Sample> = rows.iter().cycle().skip(i).take(5).cloned().collect();
                i += 5;
                c.append_samples(pb::AppendSamplesRequest {
                    batch_id: String::new(),
                    mission_id: mission.clone(),
                    samples: chunk,
                })
                .await
                .expect("ingest during load");
                count.fetch_add(1, Ordering::Relaxed);
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        }));
    }

    for transport in ["REST", "gRPC"] {
        for clients in [1usize, 16, 64] {
            query_row(
                transport,
                clients,
                "2 missions retraining",
                &http,
                &queried,
                &http_client,
                &channel,
            )
            .await;
        }
    }
    busy.store(false, Ordering::Relaxed);
    for f in feeders {
        f.await.unwrap();
    }
    let (long_to_model, long_queries) =
        long_mission_under_load(&mut client, &http, &queried, &http_client).await;
    println!();
    println!(
        "ingest: {INGEST_SAMPLES} samples streamed in messages of {INGEST_BATCH} in {ingest_seconds:.2} s = {ingest_rate:.0} samples/s (each message durable before the next)"
    );
    println!(
        "background: {} small batches ingested into 2 retraining missions during the queries",
        retrain_batches.load(Ordering::Relaxed)
    );
    println!(
        "sample-to-model ({} batches of one sample, rough_sand target, 4 paper sources): p50 {:.1} ms, p99 {:.1} ms",
        to_model.len(),
        percentile(&to_model, 0.5),
        percentile(&to_model, 0.99)
    );
    println!(
        "sample-to-model of a long mission ({LONG_MISSION_BATCHES} batches of {LONG_MISSION_BATCH} after {LONG_MISSION_SAMPLES} samples, 4 paper sources, while {LONG_MISSION_CLIENTS} REST clients made {} predicts at {:.2} ms p50, {:.2} ms p99): p50 {:.0} ms, max {:.0} ms",
        long_queries.len(),
        percentile(&long_queries, 0.5),
        percentile(&long_queries, 0.99),
        percentile(&long_to_model, 0.5),
        long_to_model.last().copied().unwrap_or(f64::NAN)
    );
    app.stop().await.unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

/// One row of the query table: `clients` concurrent clients, each sending
/// REQUESTS_PER_CLIENT one-point predicts over `transport`.
async fn query_row(
    transport: &'static str,
    clients: usize,
    background: &str,
    http: &str,
    queried: &str,
    http_client: &reqwest::Client,
    channel: &tonic::transport::Channel,
) {
    let mut tasks = Vec::new();
    for k in 0..clients {
        let (http, id, http_client) = (http.to_string(), queried.to_string(), http_client.clone());
        let mut grpc = MissionsClient::new(channel.clone());
        tasks.push(tokio::spawn(async move {
            let mut latencies = Vec::with_capacity(REQUESTS_PER_CLIENT);
            let mut errors = 0;
            for r in 0..REQUESTS_PER_CLIENT {
                let pitch = ((k * 31 + r * 7) % 300) as f64 / 10.0;
                let t = Instant::now();
                let ok = if transport == "REST" {
                    http_client
                        .post(format!("{http}/v1/missions/{id}/predict"))
                        .json(&json!({"index": "slip", "x": [[pitch]]}))
                        .send()
                        .await
                        .is_ok_and(|r| r.status().is_success())
                } else {
                    grpc.predict(pb::PredictRequest {
                        mission_id: id.clone(),
                        index: "slip".into(),
                        x: vec![pb::Point { x: vec![pitch] }],
                        y_threshold: None,
                        ..Default::default()
                    })
                    .await
                    .is_ok()
                };
                latencies.push(t.elapsed().as_secs_f64() * 1e3);
                if !ok {
                    errors += 1;
                }
            }
            (latencies, errors)
        }));
    }
    let mut all = Vec::new();
    let mut errors = 0;
    for t in tasks {
        let (l, e) = t.await.unwrap();
        all.extend(l);
        errors += e;
    }
    all.sort_by(f64::total_cmp);
    println!(
        "| {transport} | {clients} | {background} | {} | {:.2} | {:.2} | {errors} |",
        all.len(),
        percentile(&all, 0.5),
        percentile(&all, 0.99)
    );
}

/// Milliseconds from each one-sample batch's acknowledgement to the first
/// model version trained on it, seen through WatchModel, for a mission on
/// rough sand with the paper's four sources; sorted.
async fn sample_to_model(
    client: &mut MissionsClient<tonic::transport::Channel>,
    library: &[Sample],
) -> Vec<f64> {
    let mission = create_paper_mission(client, "latency").await;
    let rows: Vec<pb::Sample> = library
        .iter()
        .filter(|s| s.domain == "rough_sand" && !s.anchor && s.pitch_deg < 5.0)
        .map(to_pb)
        .collect();
    let (first, rest) = rows.split_at(10);
    let mut watch = client
        .watch_model(pb::ModelRequest {
            mission_id: mission.clone(),
            index: "slip".into(),
            with_data: false,
        })
        .await
        .unwrap()
        .into_inner();
    let mut held = 0u64;
    let mut latencies = Vec::new();
    for (k, batch) in std::iter::once(first)
        .chain(rest.chunks(1).take(40))
        .enumerate()
    {
        let reply = client
            .append_samples(pb::AppendSamplesRequest {
                batch_id: String::new(),
                mission_id: mission.clone(),
                samples: batch.to_vec(),
            })
            .await
            .unwrap()
            .into_inner();
        let acknowledged = Instant::now();
        held = reply.total;
        loop {
            let model = watch
                .message()
                .await
                .unwrap()
                .expect("the watch stays open");
            if model.status == "ready" && model.trained_on >= held {
                break;
            }
        }
        // The first batch trains the first model: a different job.
        if k > 0 {
            latencies.push(acknowledged.elapsed().as_secs_f64() * 1e3);
        }
    }
    assert!(held > 10);
    latencies.sort_by(f64::total_cmp);
    latencies
}

/// `n` gentle-slope samples (-2 to 8 degrees) of a logistic slip curve
/// with noise, seeded: a mission that has driven for a while.
fn gentle_samples(n: usize, seed: u64) -> Vec<pb::Sample> {
    let mut rng = travd_engine::base::rng::SeededRng::new(seed);
    (0..n)
        .map(|_| {
            let pitch = rng.uniform_in(-2.0, 8.0);
            let slip = 1.0 / (1.0 + (-(pitch - 14.0) / 3.0).exp()) + 0.03 * rng.normal();
            pb::Sample {
                pitch_deg: pitch,
                slip: Some(slip),
                power_w: Some(20.0 + 2.0 * pitch),
                rover: "load".into(),
                ..Default::default()
            }
        })
        .collect()
}

/// A long mission (four paper sources) grown to [`LONG_MISSION_SAMPLES`],
/// then fed [`LONG_MISSION_BATCHES`] batches while
/// [`LONG_MISSION_CLIENTS`] REST clients query `queried` without pause:
/// milliseconds from each batch's acknowledgement to its model (polled
/// every 5 ms), and the queries' latencies, both sorted.
async fn long_mission_under_load(
    client: &mut MissionsClient<tonic::transport::Channel>,
    http: &str,
    queried: &str,
    http_client: &reqwest::Client,
) -> (Vec<f64>, Vec<f64>) {
    let mission = create_paper_mission(client, "long").await;
    let append = |samples: Vec<pb::Sample>| pb::AppendSamplesRequest {
        batch_id: String::new(),
        mission_id: mission.clone(),
        samples,
    };
    let mut held = client
        .append_samples(append(gentle_samples(LONG_MISSION_SAMPLES, 1)))
        .await
        .expect("ingest")
        .into_inner()
        .total;
    wait_trained(http_client, http, &mission, held).await;

    let busy = Arc::new(AtomicBool::new(true));
    let mut queries = Vec::new();
    for k in 0..LONG_MISSION_CLIENTS {
        let (http, id, http_client, busy) = (
            http.to_string(),
            queried.to_string(),
            http_client.clone(),
            busy.clone(),
        );
        queries.push(tokio::spawn(async move {
            let mut latencies = Vec::new();
            let mut r = 0usize;
            while busy.load(Ordering::Relaxed) {
                let pitch = ((k * 31 + r * 7) % 300) as f64 / 10.0;
                r += 1;
                let t = Instant::now();
                let answer = http_client
                    .post(format!("{http}/v1/missions/{id}/predict"))
                    .json(&json!({"index": "slip", "x": [[pitch]]}))
                    .send()
                    .await
                    .expect("predict");
                assert!(answer.status().is_success(), "predict under load");
                latencies.push(t.elapsed().as_secs_f64() * 1e3);
            }
            latencies
        }));
    }
    let mut to_model = Vec::new();
    for b in 0..LONG_MISSION_BATCHES {
        let reply = client
            .append_samples(append(gentle_samples(LONG_MISSION_BATCH, 100 + b as u64)))
            .await
            .expect("ingest")
            .into_inner();
        let acknowledged = Instant::now();
        held = reply.total;
        wait_trained_every(http_client, http, &mission, held, Duration::from_millis(5)).await;
        to_model.push(acknowledged.elapsed().as_secs_f64() * 1e3);
    }
    busy.store(false, Ordering::Relaxed);
    let mut latencies = Vec::new();
    for q in queries {
        latencies.extend(q.await.expect("query task"));
    }
    to_model.sort_by(f64::total_cmp);
    latencies.sort_by(f64::total_cmp);
    (to_model, latencies)
}

/// Waits until `mission`'s slip model is ready and trained on `n` samples.
async fn wait_trained(http_client: &reqwest::Client, http: &str, mission: &str, n: u64) {
    wait_trained_every(http_client, http, mission, n, Duration::from_millis(100)).await;
}

/// [`wait_trained`], polling every `poll`.
async fn wait_trained_every(
    http_client: &reqwest::Client,
    http: &str,
    mission: &str,
    n: u64,
    poll: Duration,
) {
    loop {
        let m: serde_json::Value = http_client
            .get(format!("{http}/v1/missions/{mission}/models/slip"))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        if m["status"] == "ready" && m["trained_on"] == n {
            return;
        }
        tokio::time::sleep(poll).await;
    }
}

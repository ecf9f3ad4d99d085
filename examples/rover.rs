//! A rover client: streams a CSV of traverse samples to a mission over gRPC
//! (`Missions.StreamSamples`), then waits for the model trained on them and
//! prints its prediction at a few slopes.
//!
//! ```text
//! cargo run --example rover -- --csv samples.csv --mission m1
//! cargo run --example rover -- --csv samples.csv --create "rough sand climb" --sources gravel,bedrock
//! TRAVD_TOKEN=... cargo run --example rover -- --grpc https://travd.example:50051 --ca ca.pem --csv samples.csv --mission m1
//! ```

use std::path::PathBuf;
use std::time::Duration;

use clap::Parser;
use tokio_stream::StreamExt;
use tonic::metadata::{Ascii, MetadataValue};
use tonic::transport::{Certificate, Channel, ClientTlsConfig};
use travd::api::grpc::sample_to;
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;
use travd::samples::csv::parse_samples;

/// Streams a sample CSV to a travd mission.
#[derive(Debug, Parser)]
struct Args {
    /// The CSV of samples (travd's format: domain, pitch_deg, slip, power_w, ...).
    #[arg(long)]
    csv: PathBuf,
    /// gRPC address of travd (`https://...` when it serves TLS).
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    grpc: String,
    /// PEM certificate of the authority that signed travd's TLS certificate.
    #[arg(long)]
    ca: Option<PathBuf>,
    /// API token (an `ingest:<mission>` token streams only to its mission).
    #[arg(long, env = "TRAVD_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// Mission to stream to.
    #[arg(long, conflicts_with = "create")]
    mission: Option<String>,
    /// Create a mission of this name first.
    #[arg(long)]
    create: Option<String>,
    /// Source domains of the created mission (default: all).
    #[arg(long, value_delimiter = ',')]
    sources: Vec<String>,
    /// Samples per streamed message.
    #[arg(long, default_value_t = 20)]
    batch: usize,
    /// Name this rover gives its samples.
    #[arg(long, default_value = "rover-1")]
    rover: String,
    /// Pause between messages (milliseconds), as a rover driving would.
    #[arg(long, default_value_t = 0)]
    interval_ms: u64,
    /// Seconds to wait for the model trained on every streamed sample (0: do not wait).
    #[arg(long, default_value_t = 120)]
    wait: u64,
}

/// What a run did.
#[derive(Debug)]
struct Outcome {
    mission: String,
    accepted: u64,
    total: u64,
    model_version: Option<u64>,
}

async fn run(args: &Args) -> Result<Outcome, Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(&args.csv)
        .map_err(|e| format!("reading {}: {e}", args.csv.display()))?;
    let samples = parse_samples(&text)?;
    if samples.is_empty() || args.batch == 0 {
        return Err("nothing to stream: the CSV has no rows or --batch is 0".into());
    }
    let mut endpoint = Channel::from_shared(args.grpc.clone())?;
    if let Some(ca) = &args.ca {
        let pem = std::fs::read(ca).map_err(|e| format!("reading {}: {e}", ca.display()))?;
        endpoint = endpoint
            .tls_config(ClientTlsConfig::new().ca_certificate(Certificate::from_pem(pem)))?;
    }
    let authorization: Option<MetadataValue<Ascii>> = match &args.token {
        Some(token) => Some(
            format!("Bearer {token}")
                .parse()
                .map_err(|_| "the token is not printable ASCII")?,
        ),
        None => None,
    };
    let channel = endpoint.connect().await?;
    let mut client =
        MissionsClient::with_interceptor(channel, move |mut request: tonic::Request<()>| {
            if let Some(value) = &authorization {
                request
                    .metadata_mut()
                    .insert("authorization", value.clone());
            }
            Ok(request)
        });
    let mission = match (&args.mission, &args.create) {
        (Some(id), _) => id.clone(),
        (None, Some(name)) => {
            let created = client
                .create_mission(pb::CreateMissionRequest {
                    name: name.clone(),
                    sources: (!args.sources.is_empty()).then(|| pb::SourceList {
                        names: args.sources.clone(),
                    }),
                    indices: vec![],
                    seed: 0,
                    features: Vec::new(),
                })
                .await?
                .into_inner();
            println!("created mission {} ({name})", created.id);
            created.id
        }
        (None, None) => return Err("give --mission ID or --create NAME".into()),
    };
    // One run's batches share a prefix: a resend within the run is stored
    // once, a later run with new data is new data.
    let run = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let messages: Vec<pb::AppendSamplesRequest> = samples
        .chunks(args.batch)
        .enumerate()
        .map(|(i, chunk)| pb::AppendSamplesRequest {
            mission_id: mission.clone(),
            // Resending after a lost connection stores nothing twice.
            batch_id: format!("{}-{run}-{i}", args.rover),
            samples: chunk
                .iter()
                .map(|s| pb::Sample {
                    rover: args.rover.clone(),
                    ..sample_to(s)
                })
                .collect(),
        })
        .collect();
    let pause = Duration::from_millis(args.interval_ms);
    let stream = tokio_stream::iter(messages).throttle(pause);
    let reply = client.stream_samples(stream).await?.into_inner();
    println!(
        "streamed {} samples to {mission}: {} accepted, {} in the mission",
        samples.len(),
        reply.accepted,
        reply.total
    );
    let mut outcome = Outcome {
        mission: mission.clone(),
        accepted: reply.accepted,
        total: reply.total,
        model_version: None,
    };
    if args.wait == 0 {
        return Ok(outcome);
    }
    let mut watch = client
        .watch_model(pb::ModelRequest {
            mission_id: mission.clone(),
            index: "slip".into(),
            with_data: false,
        })
        .await?
        .into_inner();
    let ready = tokio::time::timeout(Duration::from_secs(args.wait), async {
        while let Some(model) = watch.next().await {
            let model = model?;
            if model.status == "ready" && model.trained_on == reply.total {
                return Ok::<_, tonic::Status>(Some(model));
            }
        }
        Ok(None)
    })
    .await
    .map_err(|_| {
        format!(
            "no model on all {} samples within {} s",
            reply.total, args.wait
        )
    })??
    .ok_or("the server closed the model stream")?;
    println!(
        "slip model version {} trained on {} samples",
        ready.version, ready.trained_on
    );
    let prediction = client
        .predict(pb::PredictRequest {
            mission_id: mission,
            index: "slip".into(),
            x: [5.0, 10.0, 15.0, 20.0]
                .iter()
                .map(|&p| pb::Point { x: vec![p] })
                .collect(),
            y_threshold: None,
            ..Default::default()
        })
        .await?
        .into_inner();
    println!("pitch_deg  slip_mean  interval95");
    for p in &prediction.points {
        println!(
            "{:>9.1}  {:>9.3}  [{:.3}, {:.3}]",
            p.x[0], p.mean, p.interval95_lower, p.interval95_upper
        );
    }
    outcome.model_version = Some(ready.version);
    Ok(outcome)
}

#[tokio::main]
async fn main() -> std::process::ExitCode {
    let args = Args::parse();
    match run(&args).await {
        Ok(o) => {
            let model = o
                .model_version
                .map_or_else(|| "not awaited".to_string(), |v| format!("version {v}"));
            println!(
                "done: mission {}, {} samples accepted, {} stored, slip model {model}",
                o.mission, o.accepted, o.total
            );
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use travd::api::auth::{TokenConfig, hash_token};
    use travd::api::tls::TlsFiles;
    use travd::app::{DEMO_LIBRARY, ServeConfig, start};
    use travd::samples::csv::write_samples;

    #[tokio::test]
    async fn the_rover_streams_a_csv_and_sees_its_model() {
        // Removed when dropped, at the test's end.
        let scratch = tempfile::Builder::new()
            .prefix("travd-rover-")
            .tempdir()
            .expect("creates a temporary directory");
        let dir = scratch.path();
        // A deployed server: TLS on, a token required.
        let fixtures = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tls");
        let app = start(&ServeConfig {
            store: travd::store::location::StoreLocation::Embedded(dir.join("store")),
            store_timeout: travd::store::location::DEFAULT_STORE_TIMEOUT,
            store_start_wait: travd::store::location::DEFAULT_STORE_START_WAIT,
            http: "127.0.0.1:0".parse().unwrap(),
            grpc: "127.0.0.1:0".parse().unwrap(),
            demo: true,
            training: travd::service::training_pool::TrainingPolicy {
                jobs: 2,
                ..Default::default()
            },
            ops: "127.0.0.1:0".parse().unwrap(),
            tokens: vec![TokenConfig {
                name: "ground".into(),
                sha256: hash_token("rover-test-secret"),
                scopes: vec!["admin".into()],
            }],
            store_warn_bytes: u64::MAX,
            tls: Some(TlsFiles {
                cert: fixtures.join("server.pem"),
                key: fixtures.join("server.key"),
            }),
            capacity: Default::default(),
            limits: Default::default(),
        })
        .await
        .unwrap();
        let rows: Vec<_> = parse_samples(DEMO_LIBRARY)
            .unwrap()
            .into_iter()
            .filter(|s| s.domain == "rough_sand" && !s.anchor && s.pitch_deg < 6.0)
            .collect();
        let csv = dir.join("samples.csv");
        let ca = fixtures.join("ca.pem");
        std::fs::write(&csv, write_samples(&rows)).unwrap();
        // The arguments every run here shares, then each run's own.
        let grpc = format!("https://{}", app.grpc);
        let rover = |token: &str, rest: &[&str]| {
            let mut argv = vec!["rover", "--csv", csv.to_str().unwrap(), "--grpc", &grpc];
            argv.extend(["--ca", ca.to_str().unwrap(), "--token", token]);
            argv.extend(rest);
            Args::parse_from(argv)
        };
        let args = rover(
            "rover-test-secret",
            &[
                "--create",
                "test climb",
                "--sources",
                "gravel,bedrock,compacted_sand",
                "--batch",
                "9",
            ],
        );
        let outcome = run(&args).await.unwrap();
        // Over TLS, a wrong token is refused; so is a plaintext client.
        let mut wrong = rover("guess", &["--mission", &outcome.mission]);
        let e = run(&wrong).await.unwrap_err().to_string();
        assert!(e.contains("token"), "{e}");
        wrong.grpc = format!("http://{}", app.grpc);
        wrong.ca = None;
        wrong.token = Some("rover-test-secret".into());
        assert!(run(&wrong).await.is_err(), "plaintext to a TLS listener");
        assert_eq!(outcome.accepted as usize, rows.len());
        assert_eq!(outcome.total as usize, rows.len());
        assert!(outcome.model_version.is_some_and(|v| v >= 1));
        // A mission that does not exist is a clear error, not a hang.
        let missing = rover("rover-test-secret", &["--mission", "m404"]);
        let e = run(&missing).await.unwrap_err().to_string();
        assert!(e.contains("m404"), "{e}");
        assert!(outcome.mission.starts_with('m'));
        app.stop().await.unwrap();
    }
}

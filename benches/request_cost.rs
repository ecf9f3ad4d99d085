//! Request cost benchmark (not a test): what one small query costs the
//! server, measured from outside as a user would.
//!
//! It starts the release `travd serve --demo` as its own process, trains a
//! mission on the demo library, and drives one-point predicts over REST
//! (keep-alive HTTP/1.1) and gRPC (HTTP/2) from this process with
//! `TRAVD_BENCH_CLIENTS` concurrent clients (default 16), logging at its
//! default level (`info`). The server's CPU
//! time (user + system, `/proc/<pid>/stat`) before and after a run gives
//! the CPU per request; requests/s per core is the rate over the CPU the
//! server used. Beside it, in the same run, the floor: this binary started
//! again as a minimal axum and tonic server answering the same paths with
//! the same bytes travd answered, without doing any work.
//!
//! `cargo bench --bench request_cost` (`TRAVD_BENCH_REQUESTS`, default
//! 20,000 per run; the CPU clock ticks every 10 ms). Prints a Markdown table.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use prost::Message;
use serde_json::{Value, json};
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;
use travd_test_support::scratch::ScratchDir;
use travd_test_support::server::{Server, free_port, json_of};

/// What the floor process is told: its body files and its ports.
const FLOOR_SPEC: &str = "TRAVD_BENCH_FLOOR";
/// The one point every request asks about (inside the demo data).
const PITCH_DEG: f64 = 12.0;

fn env_count(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() {
    if let Ok(spec) = std::env::var(FLOOR_SPEC) {
        floor::serve(&spec);
        return;
    }
    travd::api::tls::install_default_provider();
    let runtime = tokio::runtime::Runtime::new().expect("a runtime");
    runtime.block_on(bench());
}

/// CPU seconds (user + system) `pid` has used.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("reads /proc stat");
    // Fields after the command name, which is in parentheses and may
    // hold spaces: state is field 3, utime 14 and stime 15.
    let after = &stat[stat.rfind(')').expect("a stat line") + 2..];
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 =
        fields[11].parse::<f64>().expect("utime") + fields[12].parse::<f64>().expect("stime");
    // SAFETY: sysconf only reads a configuration value.
    let per_second = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    ticks / per_second
}

/// One run's figures.
struct Run {
    requests: usize,
    wall: Duration,
    cpu: f64,
}

impl Run {
    fn cpu_us_per_request(&self) -> f64 {
        self.cpu / self.requests as f64 * 1e6
    }
    fn requests_per_cpu_second(&self) -> f64 {
        self.requests as f64 / self.cpu
    }
    fn requests_per_second(&self) -> f64 {
        self.requests as f64 / self.wall.as_secs_f64()
    }
}

/// `requests` calls of `call` from `clients` tasks, the server `pid`'s CPU
/// measured around them (after a warm-up of a tenth as many).
async fn drive<F, Fut>(pid: u32, clients: usize, requests: usize, call: F) -> Run
where
    F: Fn(usize) -> Fut + Send + Sync + 'static,
    Fut: std::future::Future<Output = ()> + Send,
{
    let call = Arc::new(call);
    let run = |count: usize| {
        let call = call.clone();
        async move {
            let next = Arc::new(AtomicUsize::new(0));
            let tasks: Vec<_> = (0..clients)
                .map(|client| {
                    let (call, next) = (call.clone(), next.clone());
                    tokio::spawn(async move {
                        while next.fetch_add(1, Ordering::Relaxed) < count {
                            call(client).await;
                        }
                    })
                })
                .collect();
            for t in tasks {
                t.await.expect("a client task");
            }
        }
    };
    run(requests / 10).await;
    let (cpu, started) = (cpu_seconds(pid), Instant::now());
    run(requests).await;
    Run {
        requests,
        wall: started.elapsed(),
        cpu: cpu_seconds(pid) - cpu,
    }
}

/// The REST and gRPC runs against a server at `rest` / `grpc`.
async fn measure(
    pid: u32,
    rest: &str,
    grpc: &str,
    mission: &str,
    clients: usize,
    n: usize,
) -> (Run, Run) {
    let http = reqwest::Client::builder()
        .pool_max_idle_per_host(clients)
        .build()
        .expect("an HTTP client");
    let url = format!("{rest}/v1/missions/{mission}/predict");
    let body = json!({"index": "slip", "x": [[PITCH_DEG]]}).to_string();
    let rest_run = drive(pid, clients, n, move |_| {
        let request = http
            .post(&url)
            .header("content-type", "application/json")
            .body(body.clone());
        async move {
            let answer = request.send().await.expect("REST answers");
            assert!(answer.status().is_success(), "{}", answer.status());
            answer.bytes().await.expect("a body");
        }
    })
    .await;
    // One HTTP/2 connection per 16 clients, as a client library would pool.
    let mut channels = Vec::new();
    for _ in 0..clients.div_ceil(16) {
        let channel = tonic::transport::Endpoint::from_shared(grpc.to_string())
            .expect("a gRPC URL")
            .connect()
            .await
            .expect("gRPC connects");
        channels.push(MissionsClient::new(channel));
    }
    let request = pb::PredictRequest {
        mission_id: mission.to_string(),
        index: "slip".into(),
        x: vec![pb::Point { x: vec![PITCH_DEG] }],
        ..Default::default()
    };
    let grpc_run = drive(pid, clients, n, move |client| {
        let mut stub = channels[client % channels.len()].clone();
        let request = request.clone();
        async move {
            stub.predict(request).await.expect("gRPC answers");
        }
    })
    .await;
    (rest_run, grpc_run)
}

/// Trains a mission on `server` and returns its id.
async fn trained_mission(server: &Server, client: &reqwest::Client) -> String {
    let created = json_of(
        client
            .post(format!("{}/v1/missions", server.base))
            .json(&json!({
        "name": "request cost", "indices": {"slip": {}}})),
    )
    .await;
    let id = created["id"].as_str().expect("a mission id").to_string();
    let rows: Vec<Value> = (0..30)
        .map(|i| {
            let pitch = (i * 37 % 100) as f64 / 10.0;
            json!({"pitch_deg": pitch, "slip": 0.03 + pitch * 0.025 + (i % 7) as f64 * 1e-3})
        })
        .collect();
    let stored = json_of(
        client
            .post(format!("{}/v1/missions/{id}/samples", server.base))
            .json(&json!({ "samples": rows })),
    )
    .await;
    assert_eq!(stored["total"], 30, "{stored}");
    let model = format!("{}/v1/missions/{id}/models/slip", server.base);
    let deadline = Instant::now() + Duration::from_secs(300);
    while json_of(client.get(&model)).await["version"].as_u64() < Some(1) {
        assert!(Instant::now() < deadline, "a model within 5 minutes");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    id
}

/// Starts the floor on free ports answering `rest_body` and `grpc_reply`.
fn start_floor(
    rest_body: &[u8],
    grpc_reply: &pb::PredictReply,
) -> (Child, String, String, PathBuf) {
    let dir = std::env::temp_dir().join(format!("travd-floor-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a scratch directory");
    let (rest_file, grpc_file) = (dir.join("rest.json"), dir.join("grpc.bin"));
    std::fs::write(&rest_file, rest_body).expect("writes the REST body");
    std::fs::write(&grpc_file, grpc_reply.encode_to_vec()).expect("writes the gRPC reply");
    let (http, grpc) = (free_port(), free_port());
    let spec = format!(
        "{};{};{http};{grpc}",
        rest_file.display(),
        grpc_file.display()
    );
    let child = Command::new(std::env::current_exe().expect("this benchmark's path"))
        .env(FLOOR_SPEC, spec)
        .stdout(Stdio::null())
        .spawn()
        .expect("the floor starts");
    (
        child,
        format!("http://127.0.0.1:{http}"),
        format!("http://127.0.0.1:{grpc}"),
        dir,
    )
}

async fn wait_listening(url: &str) {
    let address = url.trim_start_matches("http://").to_string();
    let deadline = Instant::now() + Duration::from_secs(30);
    while tokio::net::TcpStream::connect(&address).await.is_err() {
        assert!(Instant::now() < deadline, "{url} listening within 30 s");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn bench() {
    let clients = env_count("TRAVD_BENCH_CLIENTS", 16);
    let requests = env_count("TRAVD_BENCH_REQUESTS", 20_000);
    let client = reqwest::Client::new();
    // The log at its default level, as a user runs it.
    let scratch = ScratchDir::new("request-cost");
    let mut travd = Server::start_logging(&scratch, &["--demo"], "info", &scratch.log());
    travd.wait_up(&client).await;
    let mission = trained_mission(&travd, &client).await;

    // The floor answers with exactly what travd answers.
    let rest_body = client
        .post(format!("{}/v1/missions/{mission}/predict", travd.base))
        .json(&json!({"index": "slip", "x": [[PITCH_DEG]]}))
        .send()
        .await
        .expect("REST answers")
        .bytes()
        .await
        .expect("a body");
    let channel = tonic::transport::Endpoint::from_shared(travd.grpc.clone())
        .expect("a gRPC URL")
        .connect()
        .await
        .expect("gRPC connects");
    let grpc_reply = MissionsClient::new(channel)
        .predict(pb::PredictRequest {
            mission_id: mission.clone(),
            index: "slip".into(),
            x: vec![pb::Point { x: vec![PITCH_DEG] }],
            ..Default::default()
        })
        .await
        .expect("gRPC answers")
        .into_inner();
    let (mut floor, floor_rest, floor_grpc, floor_dir) = start_floor(&rest_body, &grpc_reply);
    wait_listening(&floor_rest).await;
    wait_listening(&floor_grpc).await;

    let (travd_rest, travd_grpc) = measure(
        travd.child.id(),
        &travd.base,
        &travd.grpc,
        &mission,
        clients,
        requests,
    )
    .await;
    let (floor_rest_run, floor_grpc_run) = measure(
        floor.id(),
        &floor_rest,
        &floor_grpc,
        &mission,
        clients,
        requests,
    )
    .await;
    let _ = floor.kill();
    let _ = floor.wait();
    let _ = std::fs::remove_dir_all(floor_dir);

    println!(
        "One-point predict, {clients} clients, {requests} requests per row; answer {} B JSON, {} B protobuf",
        rest_body.len(),
        grpc_reply.encoded_len()
    );
    println!();
    println!(
        "| server | transport | requests/s | requests per CPU second | server CPU per request | x floor |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, transport, run, floor_run) in [
        ("travd", "REST", &travd_rest, &floor_rest_run),
        ("travd", "gRPC", &travd_grpc, &floor_grpc_run),
        ("floor", "REST", &floor_rest_run, &floor_rest_run),
        ("floor", "gRPC", &floor_grpc_run, &floor_grpc_run),
    ] {
        println!(
            "| {name} | {transport} | {:.0} | {:.0} | {:.1} us | {:.2} |",
            run.requests_per_second(),
            run.requests_per_cpu_second(),
            run.cpu_us_per_request(),
            run.cpu_us_per_request() / floor_run.cpu_us_per_request()
        );
    }
}

/// The stacks' floor: axum and tonic answering travd's predict paths with
/// fixed bytes, doing no work.
mod floor {
    use std::convert::Infallible;
    use std::sync::Arc;
    use std::task::{Context, Poll};

    use prost::Message;
    use tonic::codegen::{BoxFuture, Service, http};
    use travd::api::grpc_proto::v1 as pb;

    /// Serves until killed; `spec` is `rest body file;gRPC reply file;REST
    /// port;gRPC port`.
    pub fn serve(spec: &str) {
        let parts: Vec<&str> = spec.split(';').collect();
        let rest_body = axum::body::Bytes::from(std::fs::read(parts[0]).expect("the REST body"));
        let reply =
            pb::PredictReply::decode(std::fs::read(parts[1]).expect("the gRPC reply").as_slice())
                .expect("a predict reply");
        let (http_port, grpc_port): (u16, u16) = (
            parts[2].parse().expect("a port"),
            parts[3].parse().expect("a port"),
        );
        let runtime = tokio::runtime::Runtime::new().expect("a runtime");
        runtime.block_on(async move {
            let rest = axum::Router::new().route(
                "/v1/missions/{id}/predict",
                axum::routing::post(move || {
                    let body = rest_body.clone();
                    async move { ([(http::header::CONTENT_TYPE, "application/json")], body) }
                }),
            );
            let listener = tokio::net::TcpListener::bind(("127.0.0.1", http_port))
                .await
                .expect("binds the REST port");
            tokio::spawn(async move { axum::serve(listener, rest).await });
            tonic::transport::Server::builder()
                .add_service(FixedPredict(Arc::new(reply)))
                .serve(([127, 0, 0, 1], grpc_port).into())
                .await
                .expect("serves gRPC");
        });
    }

    /// `travd.v1.Missions/Predict` answering one fixed reply.
    #[derive(Clone)]
    struct FixedPredict(Arc<pb::PredictReply>);

    impl tonic::server::NamedService for FixedPredict {
        const NAME: &'static str = "travd.v1.Missions";
    }

    impl tonic::server::UnaryService<pb::PredictRequest> for FixedPredict {
        type Response = pb::PredictReply;
        type Future = std::future::Ready<Result<tonic::Response<pb::PredictReply>, tonic::Status>>;

        fn call(&mut self, _: tonic::Request<pb::PredictRequest>) -> Self::Future {
            std::future::ready(Ok(tonic::Response::new((*self.0).clone())))
        }
    }

    impl Service<http::Request<tonic::body::Body>> for FixedPredict {
        type Response = http::Response<tonic::body::Body>;
        type Error = Infallible;
        type Future = BoxFuture<Self::Response, Self::Error>;

        fn poll_ready(&mut self, _: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
            Poll::Ready(Ok(()))
        }

        fn call(&mut self, request: http::Request<tonic::body::Body>) -> Self::Future {
            let method = self.clone();
            Box::pin(async move {
                let codec =
                    tonic_prost::ProstCodec::<pb::PredictReply, pb::PredictRequest>::default();
                Ok(tonic::server::Grpc::new(codec).unary(method, request).await)
            })
        }
    }
}

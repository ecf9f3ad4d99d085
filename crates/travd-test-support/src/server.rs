//! The real `travd` binary as a child process, shared by the test binaries
//! that drive it from outside (crash, scale): free ports, start with extra
//! flags, wait until it answers, kill on drop so a failing assertion never
//! leaves a server holding the store. Its log goes to a file: a server that
//! exits at start is reported with the log's end, and one whose free port
//! was taken meanwhile (by another process's outgoing connection, say) is
//! started again on others.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::scratch::ScratchDir;

/// The JSON answer to a request (panics on a transport or decoding error:
/// for tests).
pub async fn json_of(request: reqwest::RequestBuilder) -> serde_json::Value {
    request.send().await.unwrap().json().await.unwrap()
}

/// Waits until `domain`'s `index` reference is ready on the domain's
/// current data (polled every 50 ms, at most `limit`); its view.
pub async fn reference_ready(
    client: &reqwest::Client,
    base: &str,
    domain: &str,
    index: &str,
    limit: Duration,
) -> serde_json::Value {
    let url = format!("{base}/v1/domains/{domain}/models/{index}");
    let deadline = Instant::now() + limit;
    loop {
        let r = client.get(&url).send().await.expect("GET answers");
        assert!(r.status().is_success(), "GET {url}: {}", r.status());
        let v: serde_json::Value = r.json().await.expect("JSON");
        if v["status"] == "ready" && v["version"] == v["data_version"] {
            return v;
        }
        assert_ne!(v["status"], "failed", "{v}");
        assert!(Instant::now() < deadline, "reference never ready: {v}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// A port free at the time of asking.
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A running `travd serve`.
pub struct Server {
    /// The process.
    pub child: Child,
    /// REST base URL.
    pub base: String,
    /// Operations base URL.
    pub ops: String,
    /// gRPC URL.
    pub grpc: String,
    /// How it was started, to start it again on other ports.
    launch: Launch,
    /// The store directory it owns, removed after the process is stopped.
    scratch: Option<ScratchDir>,
}

/// The store, flags, log filter and log file of a server.
struct Launch {
    dir: PathBuf,
    extra: Vec<String>,
    filter: String,
    log: PathBuf,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The `travd` binary Cargo built beside the running test or benchmark
/// (`target/<profile>/deps/<test>` runs, `target/<profile>/travd` is the
/// binary), or `TRAVD_BIN` when set.
pub fn travd_binary() -> PathBuf {
    if let Some(bin) = std::env::var_os("TRAVD_BIN") {
        return PathBuf::from(bin);
    }
    let exe = std::env::current_exe().expect("the running test's path");
    let profile = exe
        .parent()
        .and_then(Path::parent)
        .expect("a test binary under target/<profile>/deps");
    let bin = profile.join(format!("travd{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} is missing: cargo builds it for the tests and benchmarks",
        bin.display()
    );
    bin
}

/// Starts the process on three free ports: it and its three URLs.
fn spawn(launch: &Launch) -> (Child, String, String, String) {
    let (http, grpc, ops) = (free_port(), free_port(), free_port());
    let log = std::fs::File::create(&launch.log).expect("log file");
    let child = Command::new(travd_binary())
        .args(["serve", "--data-dir"])
        .arg(&launch.dir)
        .args(["--http", &format!("127.0.0.1:{http}")])
        .args(["--grpc", &format!("127.0.0.1:{grpc}")])
        .args(["--ops", &format!("127.0.0.1:{ops}")])
        .args(&launch.extra)
        .env("RUST_LOG", &launch.filter)
        .stdout(Stdio::null())
        .stderr(Stdio::from(log))
        .spawn()
        .expect("travd starts");
    (
        child,
        format!("http://127.0.0.1:{http}"),
        format!("http://127.0.0.1:{ops}"),
        format!("http://127.0.0.1:{grpc}"),
    )
}

impl Server {
    /// [`Server::start`] on a new scratch directory named after `tag`,
    /// which the server owns: dropping it stops the process, then removes
    /// the store and its log.
    pub fn start_fresh(tag: &str, extra: &[&str]) -> Self {
        let scratch = ScratchDir::new(tag);
        let mut server = Self::start(&scratch, extra);
        server.scratch = Some(scratch);
        server
    }

    /// Starts `travd serve` on `dir` with free ports and `extra` flags,
    /// logging warnings and errors to `dir` + `.log`.
    pub fn start(dir: &Path, extra: &[&str]) -> Self {
        let mut log = dir.as_os_str().to_owned();
        log.push(".log");
        Self::start_logging(dir, extra, "warn", Path::new(&log))
    }

    /// As [`Server::start`], logging at `filter` (`RUST_LOG`) to `log`.
    pub fn start_logging(dir: &Path, extra: &[&str], filter: &str, log: &Path) -> Self {
        let launch = Launch {
            dir: dir.to_path_buf(),
            extra: extra.iter().map(|s| s.to_string()).collect(),
            filter: filter.to_string(),
            log: log.to_path_buf(),
        };
        let (child, base, ops, grpc) = spawn(&launch);
        Self {
            child,
            base,
            ops,
            grpc,
            launch,
            scratch: None,
        }
    }

    /// The REST listener's address.
    pub fn http_addr(&self) -> std::net::SocketAddr {
        self.base.trim_start_matches("http://").parse().unwrap()
    }

    /// Resident memory now and at its peak (kB), from /proc.
    pub fn memory_kb(&self) -> (u64, u64) {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).unwrap();
        let field = |name: &str| -> u64 {
            let line = status.lines().find(|l| l.starts_with(name)).unwrap();
            line.split_whitespace().nth(1).unwrap().parse().unwrap()
        };
        (field("VmRSS:"), field("VmHWM:"))
    }

    /// The value of the first /metrics sample line starting with `series`.
    pub async fn metric(&self, client: &reqwest::Client, series: &str) -> Option<f64> {
        let text = client
            .get(format!("{}/metrics", self.ops))
            .send()
            .await
            .ok()?
            .text()
            .await
            .ok()?;
        text.lines()
            .find(|l| l.starts_with(series))
            .and_then(|l| l.rsplit(' ').next()?.parse().ok())
    }

    /// Sends SIGTERM and waits (at most `limit`) for the exit; the time taken.
    pub fn terminate(&mut self, limit: Duration) -> Option<Duration> {
        let started = Instant::now();
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        while started.elapsed() < limit {
            if let Ok(Some(_)) = self.child.try_wait() {
                return Some(started.elapsed());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    /// Waits until the operations port answers /healthz (at most 60 s);
    /// a start that lost one of its ports is retried on others (the URLs
    /// change, so read them after this).
    pub async fn wait_up(&mut self, client: &reqwest::Client) {
        let deadline = Instant::now() + Duration::from_secs(60);
        let mut retries = 3;
        loop {
            if let Ok(r) = client.get(format!("{}/healthz", self.ops)).send().await
                && r.status().is_success()
            {
                return;
            }
            if let Ok(Some(status)) = self.child.try_wait() {
                let log = std::fs::read_to_string(&self.launch.log).unwrap_or_default();
                if log.contains("in use") && retries > 0 {
                    retries -= 1;
                    (self.child, self.base, self.ops, self.grpc) = spawn(&self.launch);
                    continue;
                }
                let end: Vec<&str> = log.lines().rev().take(20).collect();
                panic!(
                    "travd exited at start: {status}; its log ends:\n{}",
                    end.into_iter().rev().collect::<Vec<_>>().join("\n")
                );
            }
            assert!(Instant::now() < deadline, "travd did not come up");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

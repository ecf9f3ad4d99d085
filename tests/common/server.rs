//! The real `travd` binary as a child process, shared by the test binaries
//! that drive it from outside (crash, scale): free ports, start with extra
//! flags, wait until it answers, kill on drop so a failing assertion never
//! leaves a server holding the store.

// Each test binary uses a part of this helper.
#![allow(dead_code)]

use std::net::TcpListener;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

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
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Server {
    /// Starts `travd serve` on `dir` with free ports and `extra` flags.
    pub fn start(dir: &Path, extra: &[&str]) -> Self {
        Self::start_with(dir, extra, "warn", Stdio::null())
    }

    /// As [`Server::start`], logging at `filter` (`RUST_LOG`) to `log`.
    pub fn start_logging(dir: &Path, extra: &[&str], filter: &str, log: &Path) -> Self {
        let file = std::fs::File::create(log).expect("log file");
        Self::start_with(dir, extra, filter, Stdio::from(file))
    }

    fn start_with(dir: &Path, extra: &[&str], filter: &str, stderr: Stdio) -> Self {
        let (http, grpc, ops) = (free_port(), free_port(), free_port());
        let child = Command::new(env!("CARGO_BIN_EXE_travd"))
            .args(["serve", "--data-dir"])
            .arg(dir)
            .args(["--http", &format!("127.0.0.1:{http}")])
            .args(["--grpc", &format!("127.0.0.1:{grpc}")])
            .args(["--ops", &format!("127.0.0.1:{ops}")])
            .args(extra)
            .env("RUST_LOG", filter)
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .expect("travd starts");
        Self {
            child,
            base: format!("http://127.0.0.1:{http}"),
            ops: format!("http://127.0.0.1:{ops}"),
            grpc: format!("http://127.0.0.1:{grpc}"),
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

    /// Waits until the operations port answers /healthz (at most 60 s).
    pub async fn wait_up(&mut self, client: &reqwest::Client) {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            if let Ok(r) = client.get(format!("{}/healthz", self.ops)).send().await
                && r.status().is_success()
            {
                return;
            }
            if let Ok(Some(status)) = self.child.try_wait() {
                panic!("travd exited at start: {status}");
            }
            assert!(Instant::now() < deadline, "travd did not come up");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

//! The real `travd` binary as a child process, shared by the test binaries
//! that drive it from outside (crash, scale): free ports, start with extra
//! flags, wait until it answers, kill on drop so a failing assertion never
//! leaves a server holding the store.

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
        let (http, grpc, ops) = (free_port(), free_port(), free_port());
        let child = Command::new(env!("CARGO_BIN_EXE_travd"))
            .args(["serve", "--data-dir"])
            .arg(dir)
            .args(["--http", &format!("127.0.0.1:{http}")])
            .args(["--grpc", &format!("127.0.0.1:{grpc}")])
            .args(["--ops", &format!("127.0.0.1:{ops}")])
            .args(extra)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("travd starts");
        Self {
            child,
            base: format!("http://127.0.0.1:{http}"),
            ops: format!("http://127.0.0.1:{ops}"),
        }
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

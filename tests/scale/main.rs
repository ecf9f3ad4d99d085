//! Scale of the real binary (method.md §9, docs/large-sources.md): a
//! 100,000-sample source domain posted as one CSV batch gets a sparse
//! reference (how soon is the scale benchmark's: `cargo bench --bench
//! scale`, release; a debug build's wall time here moved from 37 s to 69 s
//! with the machine's phase), a mission on it trains, a restart loads the
//! reference without refitting it, a mission holding 1,000,000 samples
//! retrains as fast as one holding 1,000, and the server's peak resident
//! memory stays under 1 GiB throughout.

use travd_test_support::server;

use std::fmt::Write as _;
use std::path::Path;
use std::time::{Duration, Instant};

use server::{Server, reference_ready};

/// How long a reference may take before the test calls it stuck.
const REFERENCE_LIMIT: Duration = Duration::from_secs(120);

use serde_json::{Value, json};

const SOURCE_SAMPLES: usize = 100_000;
const LONG_MISSION: usize = 1_000_000;
const SHORT_MISSION: usize = 1_000;
const BATCH: usize = 100_000;
/// The missions' training window: what is judged is that a retrain reads
/// the window and not what is stored beyond it, at any window size. At
/// the default 400 each retrain of the debug build takes about 10 s on
/// this source (six of them here); at 100, about one.
const WINDOW: &str = "100";

/// Peak resident memory of the server so far, from /proc (VmHWM), bytes.
fn peak_rss(server: &Server) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{}/status", server.child.id()))
        .expect("reads /proc status");
    let kib: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("VmHWM in /proc status");
    kib * 1024
}

/// SIGTERM, then wait for the graceful stop.
fn stop(mut server: Server) {
    // SAFETY: signalling our own child process.
    unsafe { libc::kill(server.child.id() as i32, libc::SIGTERM) };
    let status = server.child.wait().expect("travd stops");
    assert!(status.success(), "travd stopped with {status}");
}

/// Deterministic pseudo-random numbers in [0, 1) (SplitMix64).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `n` samples of a sigmoid slip curve and a linear power curve, pitch
/// uniform on [lo, hi), as CSV.
fn csv(domain: &str, n: usize, lo: f64, hi: f64, rng: &mut Rng) -> String {
    let mut s = String::with_capacity(n * 40);
    s.push_str("domain,pitch_deg,slip,power_w\n");
    for _ in 0..n {
        let pitch = lo + (hi - lo) * rng.next();
        let slip = 1.0 / (1.0 + (-(pitch - 15.0) / 3.0).exp()) + 0.1 * (rng.next() - 0.5);
        let power = 20.0 + 1.5 * pitch + 4.0 * (rng.next() - 0.5);
        let _ = writeln!(s, "{domain},{pitch},{slip},{power}");
    }
    s
}

async fn get(client: &reqwest::Client, url: String) -> Value {
    let r = client.get(&url).send().await.expect("GET answers");
    assert!(r.status().is_success(), "GET {url}: {}", r.status());
    r.json().await.expect("JSON")
}

async fn post_csv(client: &reqwest::Client, url: String, body: String) -> Value {
    let r = client
        .post(&url)
        .header("content-type", "text/csv")
        .body(body)
        .send()
        .await
        .expect("POST answers");
    let status = r.status();
    let v: Value = r.json().await.expect("JSON");
    assert!(status.is_success(), "POST {url}: {status} {v}");
    v
}

/// Waits until the mission's slip model was trained on `samples` stored
/// samples; returns the model view.
async fn model_on(client: &reqwest::Client, base: &str, id: &str, samples: usize) -> Value {
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        let v = get(client, format!("{base}/v1/missions/{id}/models/slip")).await;
        if v["status"] == "ready" && v["trained_on"] == samples {
            return v;
        }
        assert_ne!(v["status"], "failed", "{v}");
        assert!(
            Instant::now() < deadline,
            "model never trained on {samples}: {v}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

async fn create_mission(client: &reqwest::Client, base: &str, name: &str) -> String {
    let r = client
        .post(format!("{base}/v1/missions"))
        .json(&json!({"name": name, "sources": ["big"], "seed": 1}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let v: Value = r.json().await.unwrap();
    v["id"].as_str().unwrap().to_string()
}

/// Seconds from posting `extra` samples to the model trained on them.
async fn retrain_seconds(client: &reqwest::Client, base: &str, id: &str, stored: usize) -> f64 {
    let mut rng = Rng(stored as u64);
    let started = Instant::now();
    post_csv(
        client,
        format!("{base}/v1/missions/{id}/samples"),
        csv("target", 5, 0.0, 5.0, &mut rng),
    )
    .await;
    model_on(client, base, id, stored + 5).await;
    started.elapsed().as_secs_f64()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_large_library_and_a_long_mission_stay_fast_and_small() {
    travd::api::tls::install_default_provider();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("scale-store");
    let _ = std::fs::remove_dir_all(&dir);
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(300))
        .build()
        .unwrap();
    let mut server = Server::start(&dir, &["--max-target-samples", WINDOW]);
    server.wait_up(&client).await;
    let base = server.base.clone();
    let mut rng = Rng(7);
    let r = client
        .put(format!("{base}/v1/domains/big"))
        .json(&json!({}))
        .send()
        .await
        .expect("PUT answers");
    assert_eq!(r.status(), 200, "PUT domain big");

    let posted = Instant::now();
    let v = post_csv(
        &client,
        format!("{base}/v1/domains/big/samples"),
        csv("big", SOURCE_SAMPLES, 0.0, 30.0, &mut rng),
    )
    .await;
    assert_eq!(v["total"], SOURCE_SAMPLES);
    let slip = reference_ready(&client, &base, "big", "slip", REFERENCE_LIMIT).await;
    let seconds = posted.elapsed().as_secs_f64();
    assert_eq!(slip["model"]["n_training"], SOURCE_SAMPLES);
    assert_eq!(slip["model"]["sparse_basis"], 128);
    let power = reference_ready(&client, &base, "big", "power", REFERENCE_LIMIT).await;
    assert_eq!(
        power["model"]["sparse_basis"], 34,
        "power (linear_se): the line's two weights beside 32 inducing inputs"
    );

    eprintln!(
        "scale: the source's references ready after {:.1} s",
        posted.elapsed().as_secs_f64()
    );
    let short = create_mission(&client, &base, "short").await;
    post_csv(
        &client,
        format!("{base}/v1/missions/{short}/samples"),
        csv("target", SHORT_MISSION, 0.0, 5.0, &mut rng),
    )
    .await;
    let model = model_on(&client, &base, &short, SHORT_MISSION).await;
    assert_eq!(
        model["model"]["n_target"].to_string(),
        WINDOW,
        "the most recent {WINDOW} samples"
    );

    eprintln!(
        "scale: the short mission trained after {:.1} s",
        posted.elapsed().as_secs_f64()
    );
    let long = create_mission(&client, &base, "long").await;
    for _ in 0..LONG_MISSION / BATCH {
        post_csv(
            &client,
            format!("{base}/v1/missions/{long}/samples"),
            csv("target", BATCH, 0.0, 5.0, &mut rng),
        )
        .await;
    }
    eprintln!(
        "scale: the long mission stored after {:.1} s",
        posted.elapsed().as_secs_f64()
    );
    model_on(&client, &base, &long, LONG_MISSION).await;
    eprintln!(
        "scale: the long mission trained after {:.1} s",
        posted.elapsed().as_secs_f64()
    );
    let page = get(
        &client,
        format!("{base}/v1/missions/{long}/samples?limit=3"),
    )
    .await;
    assert_eq!(page["total"], LONG_MISSION);
    assert_eq!(page["samples"].as_array().unwrap().len(), 3);

    // The same retrain on 1,000 and on 1,000,000 stored samples: twice,
    // best of each, so a stray scheduling hiccup does not decide.
    let mut short_best = f64::INFINITY;
    let mut long_best = f64::INFINITY;
    for round in 0..2 {
        short_best = short_best
            .min(retrain_seconds(&client, &base, &short, SHORT_MISSION + 5 * round).await);
        long_best =
            long_best.min(retrain_seconds(&client, &base, &long, LONG_MISSION + 5 * round).await);
    }
    assert!(
        long_best <= 2.0 * short_best + 0.5,
        "retrain with 1e6 stored samples {long_best:.2} s, with 1e3 {short_best:.2} s"
    );
    let peak = peak_rss(&server);
    assert!(peak < 1 << 30, "peak resident memory {} MiB", peak >> 20);
    eprintln!(
        "reference ready in {seconds:.1} s; retrain {short_best:.2} s (1e3 stored) vs {long_best:.2} s (1e6); peak RSS {} MiB",
        peak >> 20
    );

    // A restart loads the reference; it does not refit it.
    stop(server);
    let mut server = Server::start(&dir, &["--max-target-samples", WINDOW]);
    server.wait_up(&client).await;
    let again = get(
        &client,
        format!("{}/v1/domains/big/models/slip", server.base),
    )
    .await;
    assert_eq!(again["status"], "ready");
    assert_eq!(again["model"]["fitted_at"], slip["model"]["fitted_at"]);
    assert_eq!(
        again["model"]["log_marginal_likelihood"],
        slip["model"]["log_marginal_likelihood"]
    );
    stop(server);
    let _ = std::fs::remove_dir_all(&dir);
}

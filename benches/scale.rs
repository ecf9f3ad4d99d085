//! Scale benchmark: how a source's cost grows with its size (method.md §9).
//!
//! Part one runs the release `travd fit` as a user would, one process per
//! size, and reads each process's wall time and peak resident memory
//! (`wait4`'s `ru_maxrss`): reference fits at n = 1e3 .. 1e5, exact and
//! sparse. Part two (criterion) times learning for a mission with one
//! 1e5-sample source and three small ones, and a 10,000-point prediction of
//! that model. Part three runs the release `travd serve` on a fresh store,
//! posts a 1e5-sample source domain as one CSV batch over REST and times
//! the batch's acknowledgement and each index's reference becoming ready
//! on it (the service's end of what `tests/scale` checks without a clock).
//!
//! `cargo bench --bench scale`; the table of docs/large-sources.md was
//! measured with it.

use std::hint::black_box;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use travd_test_support::server;

use criterion::Criterion;
use faer::Mat;
use travd_engine::base::data::Dataset;
use travd_engine::base::rng::SeededRng;
use travd_engine::hyper::fit::fit_gpr;
use travd_engine::hyper::options::FitOptions;
use travd_engine::kernels::kernel::KernelKind;
use travd_engine::learning::calibrated::RECOMMENDED;
use travd_engine::learning::search::{LearningOptions, SourceModel, learn};
use travd_engine::mixture::summary::summarize;

fn slip(pitch: f64, mid: f64) -> f64 {
    1.0 / (1.0 + (-(pitch - mid) / 3.0).exp())
}

/// `n` noisy samples of a sigmoid slip curve, pitch uniform on [0, 30].
fn slip_rows(n: usize, mid: f64, seed: u64) -> (Vec<Vec<f64>>, Vec<f64>) {
    let mut rng = SeededRng::new(seed);
    let rows: Vec<Vec<f64>> = (0..n).map(|_| vec![rng.uniform_in(0.0, 30.0)]).collect();
    let y = rows
        .iter()
        .map(|r| slip(r[0], mid) + 0.05 * rng.normal())
        .collect();
    (rows, y)
}

fn write_csv(path: &Path, n: usize) {
    let (rows, y) = slip_rows(n, 15.0, n as u64);
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).expect("creates the CSV"));
    writeln!(f, "domain,pitch_deg,slip").expect("writes");
    for (r, v) in rows.iter().zip(&y) {
        writeln!(f, "big,{},{}", r[0], v).expect("writes");
    }
}

/// Wall seconds and peak resident MiB of one `travd` run.
fn run_measured(args: &[&str]) -> (f64, f64) {
    let start = Instant::now();
    // Reaped by wait4 below, which also gives its resource usage.
    #[allow(clippy::zombie_processes)]
    let child = Command::new(env!("CARGO_BIN_EXE_travd"))
        .args(args)
        .stdout(Stdio::null())
        .spawn()
        .expect("starts travd");
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value for wait4 to fill.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: the pid is our own child; status and usage are valid pointers.
    let pid = unsafe { libc::wait4(child.id() as i32, &mut status, 0, &mut usage) };
    let wall = start.elapsed().as_secs_f64();
    assert!(
        pid > 0 && libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "travd {args:?} failed"
    );
    (wall, usage.ru_maxrss as f64 / 1024.0)
}

fn process_table(dir: &Path) {
    println!("| reference fit (`travd fit`, whole process) | n | path | time | peak RSS |");
    println!("|---|---|---|---|---|");
    let cases: [(usize, &str); 8] = [
        (500, "exact"),
        (500, "sparse"),
        (1_000, "exact"),
        (1_000, "sparse"),
        (3_000, "sparse"),
        (10_000, "sparse"),
        (30_000, "sparse"),
        (100_000, "sparse"),
    ];
    for (n, path) in cases {
        let csv: PathBuf = dir.join(format!("big_{n}.csv"));
        if !csv.exists() {
            write_csv(&csv, n);
        }
        let threshold = if path == "exact" {
            n.to_string()
        } else {
            "0".into()
        };
        let csv_arg = csv.display().to_string();
        let (wall, rss) = run_measured(&[
            "fit",
            "--csv",
            &csv_arg,
            "--domain",
            "big",
            "--index",
            "slip",
            "--json",
            "--sparse-threshold",
            &threshold,
        ]);
        println!("| slip, SE kernel | {n} | {path} | {wall:.2} s | {rss:.0} MiB |");
    }
}

/// `n` rows of a source domain with slip and power, as a CSV batch.
fn domain_csv(domain: &str, n: usize, seed: u64) -> String {
    let (rows, slip) = slip_rows(n, 15.0, seed);
    let mut rng = SeededRng::new(seed + 1);
    let mut s = String::from("domain,pitch_deg,slip,power_w\n");
    for (r, v) in rows.iter().zip(&slip) {
        let power = 20.0 + 1.5 * r[0] + 2.0 * rng.normal();
        s.push_str(&format!("{domain},{},{v},{power}\n", r[0]));
    }
    s
}

fn service_table() {
    const N: usize = 100_000;
    let runtime = tokio::runtime::Runtime::new().expect("a runtime");
    runtime.block_on(async {
        travd::api::tls::install_default_provider();
        let client = reqwest::Client::builder()
            .timeout(Duration::from_secs(600))
            .build()
            .expect("a client");
        let mut server = server::Server::start_fresh("scale-bench", &[]);
        server.wait_up(&client).await;
        let base = server.base.clone();
        let body = domain_csv("big", N, 11);
        let posted = Instant::now();
        let answer = client
            .post(format!("{base}/v1/domains/big/samples"))
            .header("content-type", "text/csv")
            .body(body)
            .send()
            .await
            .expect("POST answers");
        assert!(answer.status().is_success(), "POST: {}", answer.status());
        let acknowledged = posted.elapsed().as_secs_f64();
        let limit = Duration::from_secs(600);
        server::reference_ready(&client, &base, "big", "slip", limit).await;
        let slip = posted.elapsed().as_secs_f64();
        server::reference_ready(&client, &base, "big", "power", limit).await;
        let power = posted.elapsed().as_secs_f64();
        println!();
        println!("| `travd serve`, one {N}-sample source posted as one CSV batch | seconds after the POST |");
        println!("|---|---|");
        println!("| batch acknowledged (stored) | {acknowledged:.2} s |");
        println!("| slip reference ready (sparse, SE kernel) | {slip:.2} s |");
        println!("| power reference ready (sparse, `linear_se`) | {power:.2} s |");
        println!();
    });
}

fn small_source(name: &str, mid: f64, seed: u64) -> SourceModel {
    let (rows, y) = slip_rows(200, mid, seed);
    let data = Dataset::new(&rows, &y).expect("valid");
    let (model, _) =
        fit_gpr(data, KernelKind::SquaredExponential, &FitOptions::default()).expect("fits");
    SourceModel {
        name: name.into(),
        model: Arc::new(model),
    }
}

fn mission_benchmarks(c: &mut Criterion) {
    let (rows, y) = slip_rows(100_000, 15.0, 1);
    let big = Dataset::new(&rows, &y).expect("valid");
    let start = Instant::now();
    let (model, report) =
        fit_gpr(big, KernelKind::SquaredExponential, &FitOptions::default()).expect("fits");
    eprintln!(
        "in-process sparse fit of 100,000 samples: {:.2} s, bound {:.1}, basis {:?}",
        start.elapsed().as_secs_f64(),
        report.log_marginal_likelihood,
        report.basis_size
    );
    let mut sources = vec![SourceModel {
        name: "big".into(),
        model: Arc::new(model),
    }];
    sources.push(small_source("a", 11.0, 2));
    sources.push(small_source("b", 17.0, 3));
    sources.push(small_source("c", 21.0, 4));
    let (t_rows, t_y) = slip_rows(120, 16.0, 5);
    let (t_rows, t_y): (Vec<_>, Vec<_>) = t_rows
        .into_iter()
        .zip(t_y)
        .filter(|(r, _)| r[0] < 5.0)
        .unzip();
    let target = Dataset::new(&t_rows, &t_y).expect("valid");
    let options = LearningOptions {
        method: RECOMMENDED,
        ..Default::default()
    };
    let mut group = c.benchmark_group("mission_one_1e5_source_three_small");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(10));
    group.bench_function(format!("learning_n_T_{}", target.len()), |b| {
        b.iter(|| learn(black_box(&sources), &target, &options).expect("learns"))
    });
    let learned = learn(&sources, &target, &options).expect("learns").model;
    let x = Mat::from_fn(10_000, 1, |i, _| 30.0 * i as f64 / 9_999.0);
    group.bench_function("predict_10000_points", |b| {
        b.iter(|| {
            let p = learned.predict(black_box(x.as_ref())).expect("predicts");
            summarize(&p, x.as_ref(), Some(0.6))
        })
    });
    group.finish();
}

fn main() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("scale");
    std::fs::create_dir_all(&dir).expect("creates the data directory");
    process_table(&dir);
    service_table();
    let mut c = Criterion::default().configure_from_args();
    mission_benchmarks(&mut c);
    c.final_summary();
}

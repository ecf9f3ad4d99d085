//! The command-line contract: `travd fit` and `travd learn` on a small CSV,
//! run as the real binary; `backup`: `travd backup` and `travd restore`
//! against a running service.

mod backup;

use std::path::PathBuf;
use std::process::Command;

use travd_test_support::scratch;

use serde_json::Value;
use travd_engine::base::data::points;
use travd_engine::base::rng::SeededRng;
use travd_engine::export::ModelExport;

use scratch::ScratchDir;

/// `contents` written to `name` in `dir` (made if missing).
fn temp_file(dir: &ScratchDir, name: &str, contents: &str) -> PathBuf {
    std::fs::create_dir_all(dir).expect("temp dir");
    let path = dir.join(name);
    std::fs::write(&path, contents).expect("write temp file");
    path
}

/// Three surfaces at discrete tilts with anchors, like a small library.
fn small_library() -> String {
    let mut rng = SeededRng::new(11);
    let mut s = String::from("domain,pitch_deg,slip,power_w,anchor,rover\n");
    for (domain, mid) in [("sand", 12.0), ("gravel", 18.0), ("target", 13.0)] {
        for tilt in [0.0, 5.0, 10.0, 15.0, 20.0] {
            for _ in 0..8 {
                let p: f64 = tilt + rng.normal();
                let slip = 1.0 / (1.0 + (-(p - mid) / 3.0f64).exp()) + 0.04 * rng.normal();
                let power = 20.0 + 1.1 * p + rng.normal();
                s.push_str(&format!("{domain},{p},{slip},{power},0,r1\n"));
            }
        }
        s.push_str(&format!("{domain},0,0,,1,\n{domain},35,1,,1,\n"));
    }
    s
}

fn travd(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_travd"))
        .args(args)
        .output()
        .expect("runs travd")
}

/// Reads a JSON file the binary wrote.
fn read_json(path: &std::path::Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Runs `travd eval --evaluation which` and asserts it succeeded.
fn run_eval(csv: &std::path::Path, which: &str, out_dir: &std::path::Path) {
    let out = travd(&[
        "eval",
        "--csv",
        csv.to_str().unwrap(),
        "--evaluation",
        which,
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "eval {which}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn fit_prints_hyperparameters_and_marked_training_data() {
    let dir = ScratchDir::new("cli");
    let csv = temp_file(&dir, "fit.csv", &small_library());
    let out = travd(&[
        "fit",
        "--csv",
        csv.to_str().unwrap(),
        "--domain",
        "sand",
        "--index",
        "slip",
        "--with-data",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["kernel"], "squared_exponential");
    assert!(v["hyperparameters"]["a1"].as_f64().unwrap() > 0.0);
    assert!(v["noise_variance"].as_f64().unwrap() > 0.0);
    assert!(v["log_marginal_likelihood"].as_f64().unwrap().is_finite());
    assert_eq!(v["n_measured"], 40);
    assert_eq!(v["n_anchors"], 2);
    let anchors: Vec<bool> = v["training_data"]["anchor"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_bool().unwrap())
        .collect();
    assert_eq!(anchors.len(), 42);
    assert_eq!(anchors.iter().filter(|a| **a).count(), 2);

    let power = travd(&[
        "fit",
        "--csv",
        csv.to_str().unwrap(),
        "--domain",
        "sand",
        "--index",
        "power",
        "--json",
    ]);
    let v: Value = serde_json::from_slice(&power.stdout).unwrap();
    // Power's default is a line and a departure from it: both parts'
    // hyperparameters are printed.
    assert_eq!(v["kernel"], "linear_se");
    assert!(v["hyperparameters"]["a4"].as_f64().unwrap() > 0.0);
    assert!(v["hyperparameters"]["a1"].as_f64().unwrap() > 0.0);
    assert_eq!(v["n_anchors"], 0);
}

#[test]
fn learn_prints_an_export_that_recomputes_its_predictions() {
    let dir = ScratchDir::new("cli");
    let csv = temp_file(&dir, "learn.csv", &small_library());
    let out = travd(&[
        "learn",
        "--csv",
        csv.to_str().unwrap(),
        "--target",
        "target",
        "--sources",
        "sand,gravel",
        "--index",
        "slip",
        "--train-max-slope",
        "7",
        "--lambda-threshold",
        "0.5",
        "--predict",
        "0:30:5",
        "--with-data",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let predictions = v["predictions"].as_array().unwrap();
    assert_eq!(predictions.len(), 7);
    // Target rows below 7 degrees: the 0 and 5 degree tilts, pitch noise aside.
    let n_target = v["n_target"].as_u64().unwrap();
    assert!((12..=20).contains(&n_target), "{n_target}");
    assert!(
        v["training_data"]["target"]["x"]
            .as_array()
            .unwrap()
            .iter()
            .all(|x| x[0].as_f64().unwrap() < 7.0)
    );
    let export: ModelExport = serde_json::from_value(v.clone()).unwrap();
    let model = export.to_model().unwrap();
    let x = points(&(0..7).map(|i| vec![5.0 * i as f64]).collect::<Vec<_>>()).unwrap();
    let p = model.predict(x.as_ref()).unwrap();
    for (i, printed) in predictions.iter().enumerate() {
        let mix = p.observation(i);
        assert!((mix.mean() - printed["mean"].as_f64().unwrap()).abs() < 1e-12);
        assert!((mix.variance() - printed["variance"].as_f64().unwrap()).abs() < 1e-12);
        let lo = printed["interval95"][0].as_f64().unwrap();
        let hi = printed["interval95"][1].as_f64().unwrap();
        assert!((mix.cdf(hi) - mix.cdf(lo) - 0.95).abs() < 1e-9);
        let risk = printed["p_risk"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&risk));
        assert!(
            printed["latent_variance"].as_f64().unwrap() < printed["variance"].as_f64().unwrap()
        );
    }
}

#[test]
fn malformed_csv_is_an_error_naming_its_line() {
    let dir = ScratchDir::new("cli");
    let csv = temp_file(
        &dir,
        "bad.csv",
        "domain,pitch_deg,slip,power_w\nsand,1,0.1,20\nsand,2,zero,21\n",
    );
    let out = travd(&[
        "fit",
        "--csv",
        csv.to_str().unwrap(),
        "--domain",
        "sand",
        "--index",
        "slip",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 3") && err.contains("slip"), "{err}");
    let missing = travd(&[
        "fit",
        "--csv",
        "/nonexistent/x.csv",
        "--domain",
        "sand",
        "--index",
        "slip",
    ]);
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("cannot read"));
    let bad_index = travd(&[
        "fit",
        "--csv",
        csv.to_str().unwrap(),
        "--domain",
        "sand",
        "--index",
        "energy",
    ]);
    assert!(String::from_utf8_lossy(&bad_index.stderr).contains("unknown index"));
}

#[test]
fn demo_library_runs_evaluation_one_end_to_end() {
    let dir = ScratchDir::new("eval");
    let csv = dir.join("surfaces.csv");
    let made = travd(&["demo-data", "--out", csv.to_str().unwrap()]);
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let params = read_json(&dir.join("surfaces.params.json"));
    assert_eq!(params["surfaces"].as_array().unwrap().len(), 9);
    // The committed library is exactly what the generator makes.
    let committed = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/demo/surfaces.csv"
    ))
    .unwrap();
    assert_eq!(std::fs::read_to_string(&csv).unwrap(), committed);

    let out_dir = dir.join("results");
    run_eval(&csv, "1", &out_dir);
    let report = read_json(&out_dir.join("evaluation1.json"));
    let targets = report["targets"].as_array().unwrap();
    assert_eq!(targets.len(), 4);
    for t in targets {
        // Split rule: every target trains on its rows below 5 degrees only.
        assert!(t["n_train"].as_u64().unwrap() > 20);
        for method in ["gpr_naive", "gpr_conventional", "ms_tgpr"] {
            let s = &t[method];
            assert!(
                s["rmse"].as_f64().unwrap() >= 0.0 && s["loglik"].as_f64().unwrap().is_finite()
            );
            assert!(s["kld"].as_f64().unwrap() >= 0.0, "{method}: {s}");
        }
        let weights: f64 = t["similarities"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["weight"].as_f64().unwrap())
            .sum();
        assert!((weights - 1.0).abs() < 1e-9);
    }
    assert!(
        std::fs::read_to_string(out_dir.join("evaluation1.md"))
            .unwrap()
            .contains("| rough_sand |")
    );
}

#[test]
fn tiny_library_runs_every_evaluation_end_to_end() {
    use travd::demo::{DemoParameters, generate};
    use travd::samples::csv::write_samples;
    let mut params = DemoParameters::paper_like(5);
    params.windows_per_traverse = 4;
    for s in &mut params.surfaces {
        s.traverses_per_tilt = 1;
    }
    let dir = ScratchDir::new("cli");
    let csv = temp_file(&dir, "tiny-library.csv", &write_samples(&generate(&params)));
    let out_dir = ScratchDir::new("eval-all");
    run_eval(&csv, "all", &out_dir);
    for stem in [
        "reference",
        "evaluation1",
        "evaluation2",
        "evaluation3",
        "evaluation4",
        "evaluation5",
    ] {
        let json = read_json(&out_dir.join(format!("{stem}.json")));
        assert!(json.is_object(), "{stem}");
        assert!(
            std::fs::metadata(out_dir.join(format!("{stem}.md")))
                .unwrap()
                .len()
                > 100,
            "{stem}.md"
        );
    }
    for figure in [
        "reference_slip",
        "reference_power",
        "evaluation1",
        "evaluation2",
        "evaluation3",
        "evaluation4",
        "evaluation5",
    ] {
        let svg = std::fs::read_to_string(out_dir.join(format!("{figure}.svg"))).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("</svg>") && svg.contains("<polyline"),
            "{figure}.svg"
        );
    }
    let reference = read_json(&out_dir.join("reference.json"));
    // Nine surfaces, slip and power; every fourth measured sample tests.
    let results = reference["results"].as_array().unwrap();
    assert_eq!(results.len(), 18);
    for r in results {
        let (train, test) = (
            r["n_train"].as_u64().unwrap(),
            r["n_test"].as_u64().unwrap(),
        );
        assert_eq!(test, (train + test) / 4, "{}", r["domain"]);
    }
    let range = read_json(&out_dir.join("evaluation3.json"));
    for t in range["targets"].as_array().unwrap() {
        assert_eq!(
            t["sources"].as_array().unwrap().len(),
            8,
            "all other surfaces are sources"
        );
        // Training rows can only grow with the maximum slope.
        let first: Vec<u64> = t["cells"]
            .as_array()
            .unwrap()
            .iter()
            .take(8)
            .map(|c| c["n_train"].as_u64().unwrap())
            .collect();
        assert!(first.windows(2).all(|w| w[0] <= w[1]), "{first:?}");
    }
    let counts = read_json(&out_dir.join("evaluation2.json"));
    for t in counts["targets"].as_array().unwrap() {
        let sets: Vec<u64> = t["counts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["sets"].as_u64().unwrap())
            .collect();
        assert_eq!(sets, vec![8, 20, 20, 20, 1]);
        let target = t["target"].as_str().unwrap();
        for c in t["counts"].as_array().unwrap() {
            for set in c["per_set"].as_array().unwrap() {
                assert!(
                    set[0].as_array().unwrap().iter().all(|s| s != target),
                    "a target is never its own source"
                );
            }
        }
    }
    let risk = read_json(&out_dir.join("evaluation4.json"));
    for t in risk["targets"].as_array().unwrap() {
        let thresholds = t["thresholds"].as_array().unwrap();
        // A higher p_th labels fewer points High: true positives cannot grow.
        let tp: Vec<u64> = thresholds
            .iter()
            .map(|r| r["confusion"]["true_high"].as_u64().unwrap())
            .collect();
        assert!(tp.windows(2).all(|w| w[1] <= w[0]), "{tp:?}");
        let n_high = t["n_high"].as_u64().unwrap();
        for r in thresholds {
            let c = &r["confusion"];
            assert_eq!(
                c["true_high"].as_u64().unwrap() + c["false_low"].as_u64().unwrap(),
                n_high
            );
        }
    }
    assert_eq!(
        read_json(&out_dir.join("evaluation5.json"))["index"],
        "power"
    );

    // Leave one surface out: every surface a target once, never its own
    // source, every method scored, counts consistent.
    run_eval(&csv, "loo", &out_dir);
    let loo = read_json(&out_dir.join("loo.json"));
    let reports = loo.as_array().unwrap();
    assert_eq!(
        reports
            .iter()
            .map(|r| r["index"].as_str().unwrap())
            .collect::<Vec<_>>(),
        ["slip", "power"]
    );
    for report in reports {
        let targets = report["targets"].as_array().unwrap();
        assert_eq!(targets.len(), 9);
        for t in targets {
            let n_test = t["n_test"].as_u64().unwrap();
            let methods: Vec<&str> = t["methods"]
                .as_array()
                .unwrap()
                .iter()
                .map(|m| m["method"].as_str().unwrap())
                .collect();
            assert_eq!(
                methods,
                [
                    "paper",
                    "refined",
                    "stacking",
                    "pseudo_bma",
                    "marginal",
                    "marginal_open"
                ]
            );
            for m in t["methods"].as_array().unwrap() {
                assert!(m["covered"].as_u64().unwrap() <= n_test);
                let sources: std::collections::BTreeSet<&str> = m["weights"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|w| w[0].as_str().unwrap())
                    .collect();
                // marginal lists only its non-negligible components.
                assert!(
                    (1..=8).contains(&sources.len()),
                    "sources are among the other eight surfaces"
                );
                assert!(!sources.contains(t["target"].as_str().unwrap()));
                let total: f64 = m["weights"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|w| w[1].as_f64().unwrap())
                    .sum();
                assert!((total - 1.0).abs() < 1e-9, "weights sum to 1: {total}");
                if let Some(c) = m["confusion"].as_object() {
                    let sum: u64 = c.values().map(|v| v.as_u64().unwrap()).sum();
                    assert_eq!(sum, n_test);
                }
            }
        }
    }
}

/// `travd eval --evaluation features`: on a library with roll and
/// roughness, one leave-one-out report per feature set; on one without,
/// refused at once, naming the missing feature and the generator flag.
#[test]
fn the_feature_comparison_runs_on_a_terrain_library_and_refuses_others() {
    let dir = ScratchDir::new("features");
    let terrain = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/demo/terrain.csv"
    ))
    .unwrap();
    let keep = ["domain,", "gravel,", "bedrock,", "loose_sand,"];
    let subset: String = terrain
        .lines()
        .filter(|l| keep.iter().any(|k| l.starts_with(k)))
        .map(|l| format!("{l}\n"))
        .collect();
    let csv = dir.join("terrain.csv");
    std::fs::create_dir_all(csv.parent().unwrap()).unwrap();
    std::fs::write(&csv, subset).unwrap();
    let out_dir = dir.join("results");
    run_eval(&csv, "features", &out_dir);
    let report = read_json(&out_dir.join("features.json"));
    let sets = report["sets"].as_array().unwrap();
    let features: Vec<usize> = sets
        .iter()
        .map(|s| s["features"].as_array().unwrap().len())
        .collect();
    assert_eq!(features, [1, 2, 3]);
    for s in sets {
        let targets = s["report"]["targets"].as_array().unwrap();
        assert_eq!(targets.len(), 3);
        for t in targets {
            let m = &t["methods"][0];
            assert_eq!(m["method"], "marginal_open");
            assert!(m["scores"]["loglik"].as_f64().unwrap().is_finite());
        }
    }
    let md = std::fs::read_to_string(out_dir.join("features.md")).unwrap();
    assert!(md.contains("pitch_deg + roll_deg + roughness_m") && md.contains("| **all** |"));

    let bundled = concat!(env!("CARGO_MANIFEST_DIR"), "/data/demo/surfaces.csv");
    let refused = travd(&[
        "eval",
        "--csv",
        bundled,
        "--evaluation",
        "features",
        "--out",
        dir.join("none").to_str().unwrap(),
    ]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains("lacks roughness_m") && err.contains("--terrain-effects"),
        "{err}"
    );
}

#[test]
fn process_dates_samples_from_the_start_time_and_refuses_a_log_on_its_own_clock() {
    let dir = ScratchDir::new("cli-process");
    std::fs::create_dir_all(&dir).expect("temp dir");
    let root = env!("CARGO_MANIFEST_DIR");
    let log = format!("{root}/data/example/traverse.jsonl");
    let vehicle = format!("{root}/data/example/rover.toml");
    let out_csv = dir.join("example.csv");
    let process = |extra: &[&str]| {
        let mut args = vec![
            "process",
            "--log",
            &log,
            "--vehicle",
            &vehicle,
            "--domain",
            "example_slope",
            "--out",
            out_csv.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        travd(&args)
    };

    // The example log counts seconds from its own start.
    let refused = process(&[]);
    assert!(!refused.status.success());
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(stderr.contains("--start-time"), "{stderr}");
    assert!(!out_csv.exists(), "nothing written from a refused log");

    let done = process(&["--start-time", "2026-12-21T09:30:00Z"]);
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let samples = travd::samples::csv::parse_samples(&std::fs::read_to_string(&out_csv).unwrap())
        .expect("the written CSV parses");
    assert_eq!(samples.len(), 11);
    let times: Vec<f64> = samples
        .iter()
        .map(|s| {
            travd::domain::SampleTime::parse("time", s.time.as_deref().unwrap())
                .unwrap()
                .unix_seconds()
        })
        .collect();
    // 1797845400 s = 2026-12-21T09:30:00Z; windows of 1 s from there.
    let start = 1_797_845_400.0;
    assert!(
        times.iter().all(|t| (start..start + 15.0).contains(t)),
        "{times:?}"
    );
    assert!(
        times.windows(2).all(|w| w[1] - w[0] >= 1.0 - 1e-9),
        "{times:?}"
    );
}

/// Every command's help describes the command: no development notes (why
/// a type is boxed, what the code does "so far", which issue asked for it).
#[test]
fn help_carries_no_development_talk() {
    let commands: [&[&str]; 9] = [
        &["--help"],
        &["serve", "--help"],
        &["fit", "--help"],
        &["learn", "--help"],
        &["demo-data", "--help"],
        &["eval", "--help"],
        &["process", "--help"],
        &["hash-token", "--help"],
        &["help", "serve"],
    ];
    for args in commands {
        let out = travd(args);
        assert!(out.status.success(), "travd {args:?}: {out:?}");
        let help = String::from_utf8_lossy(&out.stdout).to_lowercase();
        assert!(help.len() > 100, "travd {args:?} printed {help:?}");
        for phrase in ["boxed", "so far", "issue ", "todo"] {
            assert!(
                !help.contains(phrase),
                "travd {args:?} says {phrase:?}:\n{help}"
            );
        }
    }
}

/// A serve whose address is taken says which listener and which address,
/// and exits with an error before serving anything.
#[test]
fn a_listener_whose_address_is_taken_is_named_with_it() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    let addr = taken.local_addr().expect("its address");
    let dir = ScratchDir::new("serve-taken");
    for (flag, listener) in [("--grpc", "gRPC"), ("--ops", "ops")] {
        let out = travd(&[
            "serve",
            "--data-dir",
            dir.to_str().expect("a UTF-8 path"),
            "--demo",
            "false",
            "--http",
            "127.0.0.1:0",
            if flag == "--grpc" { "--ops" } else { "--grpc" },
            "127.0.0.1:0",
            flag,
            &addr.to_string(),
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "serve ran on a taken port: {stderr}");
        let expected = format!("the {listener} listener cannot listen on {addr}");
        assert!(stderr.contains(&expected), "{flag}: {stderr}");
    }
    drop(taken);
}

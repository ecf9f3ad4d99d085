//! The README's tour, run as a reader would run it: its shell block against
//! a started `travd serve --demo`, and every figure its answer tables state
//! compared with what the commands printed, at the precision shown.

use serde_json::Value;

use crate::server::Server;

/// The README's text.
const README: &str = include_str!("../../README.md");

/// The tour's shell block, pointed at `server` and the demo library.
fn tour_script(server: &Server) -> String {
    let from_tour = README
        .split_once("## A five-minute tour")
        .expect("the README has its tour")
        .1;
    let block = from_tour
        .split_once("```sh\n")
        .and_then(|(_, rest)| rest.split_once("\n```"))
        .expect("the tour has a shell block")
        .0;
    let csv = concat!(env!("CARGO_MANIFEST_DIR"), "/data/demo/surfaces.csv");
    let rest = server.base.trim_start_matches("http://");
    let ops = server.ops.trim_start_matches("http://");
    block
        .replace("localhost:8080", rest)
        .replace("localhost:9090", ops)
        .replace("data/demo/surfaces.csv", csv)
}

/// Every JSON object in `text`, in order: the tour's commands print one
/// answer after another with no separator.
fn json_objects(text: &str) -> Vec<Value> {
    let mut out = Vec::new();
    let mut at = 0;
    while let Some(open) = text[at..].find('{') {
        let start = at + open;
        let mut stream = serde_json::Deserializer::from_str(&text[start..]).into_iter::<Value>();
        match stream.next() {
            Some(Ok(v)) => {
                at = start + stream.byte_offset();
                out.push(v);
            }
            _ => at = start + 1,
        }
    }
    out
}

/// The numbers written in a table cell ("3,038 [2,560, 3,982]"), each with
/// the text it was written as.
fn stated_numbers(cell: &str) -> Vec<String> {
    cell.split(|c: char| c.is_whitespace() || c == '[' || c == ']')
        .map(|t| t.trim_end_matches(',').replace(',', ""))
        .filter(|t| !t.is_empty() && t.parse::<f64>().is_ok())
        .collect()
}

/// Whether `value` reads as `stated` at the precision `stated` is written in.
fn reads_as(value: f64, stated: &str) -> bool {
    let shown = match stated.split_once('e') {
        Some((mantissa, _)) => {
            let decimals = mantissa.split_once('.').map_or(0, |(_, d)| d.len());
            format!("{value:.decimals$e}")
        }
        None => {
            let decimals = stated.split_once('.').map_or(0, |(_, d)| d.len());
            format!("{value:.decimals$}")
        }
    };
    shown == stated || shown.parse::<f64>().ok() == stated.parse::<f64>().ok()
}

/// The rows of the README table whose header line starts with `header`,
/// each as its cells.
fn table(header: &str) -> Vec<Vec<String>> {
    let mut lines = README.lines().skip_while(|l| !l.starts_with(header));
    lines
        .next()
        .unwrap_or_else(|| panic!("README has no table {header:?}"));
    lines
        .skip(1)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            l.trim_matches('|')
                .split(" | ")
                .map(|c| c.trim().to_string())
                .collect()
        })
        .collect()
}

/// `spread`'s median and interval, scaled by `scale`.
fn spread(v: &Value, scale: f64) -> Vec<f64> {
    ["median", "lower", "upper"]
        .iter()
        .map(|k| v[k].as_f64().unwrap_or_else(|| panic!("{k} of {v}")) * scale)
        .collect()
}

/// Compares a cell's stated numbers with `actual`, one for one.
fn check(what: &str, cell: &str, actual: &[f64], wrong: &mut Vec<String>) {
    let stated = stated_numbers(cell);
    if stated.len() != actual.len() {
        wrong.push(format!(
            "{what}: {cell:?} states {stated:?}, the answer has {actual:?}"
        ));
        return;
    }
    for (s, a) in stated.iter().zip(actual) {
        if !reads_as(*a, s) {
            wrong.push(format!("{what}: the README says {s}, the service {a}"));
        }
    }
}

#[test]
fn a_figure_reads_as_stated_only_at_its_precision() {
    assert!(reads_as(0.9106, "0.911"));
    assert!(!reads_as(0.904, "0.911"));
    assert!(reads_as(3038.4, "3038"));
    assert!(reads_as(6.2e-13, "6e-13"));
    assert!(!reads_as(6.6e-13, "6e-13"));
    assert_eq!(
        stated_numbers("3,038 [2,560, 3,982]"),
        ["3038", "2560", "3982"]
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_readme_tour_runs_and_prints_the_figures_it_states() {
    travd::api::tls::install_default_provider();
    let http = reqwest::Client::new();
    let mut server = Server::start_fresh("contract-tour", &["--demo"]);
    server.wait_up(&http).await;
    let work = crate::fresh_dir("tour");
    std::fs::create_dir_all(&work).unwrap();
    let script = tour_script(&server);
    let cwd = work.to_path_buf();
    let out = tokio::task::spawn_blocking(move || {
        std::process::Command::new("timeout")
            .args(["900", "bash", "-eu", "-c", &script])
            .current_dir(cwd)
            .output()
    })
    .await
    .unwrap()
    .expect("bash runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "the tour failed ({}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let answers = json_objects(&stdout);
    let route = answers
        .iter()
        .find(|v| v.get("p_safe").is_some())
        .unwrap_or_else(|| panic!("no route answer in:\n{stdout}"));
    let model = answers
        .iter()
        .find(|v| v.get("trained_on").is_some() && v["status"] == "ready")
        .unwrap_or_else(|| panic!("no ready model in:\n{stdout}"));

    // Shown when the test fails, to bring the README up to date from.
    println!("the route's answer: {route:#}\nthe slip model: {model}");

    // What the prose says of the run.
    assert!(README.contains(&format!("{} gentle samples", model["trained_on"])));
    assert_eq!(route["samples"], 20_000, "{route}");
    assert_eq!(route["seed"], 0, "{route}");
    assert!(README.contains("20,000 draws, seed 0"));

    let mut wrong = Vec::new();
    let totals = table("| route | answer |");
    let total = |name: &str| -> String {
        totals
            .iter()
            .find(|r| r[0] == name)
            .unwrap_or_else(|| panic!("README's route table has no row {name:?}"))[1]
            .clone()
    };
    let number = |pointer: &str| route.pointer(pointer).and_then(Value::as_f64).unwrap();
    check(
        "P(safe)",
        &total("P(safe)"),
        &[number("/p_safe/p")],
        &mut wrong,
    );
    check(
        "its standard error",
        &total("its standard error"),
        &[number("/p_safe/standard_error")],
        &mut wrong,
    );
    check(
        "P(stuck)",
        &total("P(stuck)"),
        &[number("/p_stuck/p")],
        &mut wrong,
    );
    check(
        "time",
        &total("time (s), median [95%]"),
        &spread(&route["time_s"], 1.0),
        &mut wrong,
    );
    check(
        "energy",
        &total("energy (kJ), median [95%]"),
        &spread(&route["energy_j"], 1e-3),
        &mut wrong,
    );
    check(
        "P(over budget)",
        &total("P(energy over budget)"),
        &[number("/p_over_budget/p")],
        &mut wrong,
    );
    check(
        "riskiest segment",
        &total("riskiest segment"),
        &[number("/riskiest_segment")],
        &mut wrong,
    );

    let rows = table("| segment | slip mean [95%] |");
    let segments = route["segments"].as_array().unwrap();
    assert_eq!(rows.len(), segments.len(), "one row per segment");
    for (i, (row, s)) in rows.iter().zip(segments).enumerate() {
        let slip: Vec<f64> = match s["slip"].as_object() {
            Some(_) => ["mean", "lower", "upper"]
                .iter()
                .map(|k| s["slip"][k].as_f64().unwrap())
                .collect(),
            None => Vec::new(),
        };
        check(&format!("segment {i} slip"), &row[1], &slip, &mut wrong);
        check(
            &format!("segment {i} p_risk"),
            &row[2],
            &[s["p_risk"].as_f64().unwrap()],
            &mut wrong,
        );
        check(
            &format!("segment {i} time"),
            &row[3],
            &spread(&s["time_s"], 1.0),
            &mut wrong,
        );
        check(
            &format!("segment {i} energy"),
            &row[4],
            &spread(&s["energy_j"], 1e-3),
            &mut wrong,
        );
    }
    assert!(
        wrong.is_empty(),
        "the README's tour is stale:\n{}",
        wrong.join("\n")
    );
}

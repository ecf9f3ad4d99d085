//! `travd backup` while a rover streams into the running service, then
//! `travd restore` and a service started on the restored store: every
//! batch acknowledged before the backup began is there, no batch in part,
//! and the models come back.

use std::time::{Duration, Instant};

use serde_json::{Value, json};
use travd_test_support::rover::Rover;
use travd_test_support::scratch::ScratchDir;
use travd_test_support::server::{Server, json_of, travd_binary};

const BATCH: usize = 5;

fn batch(b: usize) -> Value {
    let rows: Vec<Value> = (0..BATCH)
        .map(|j| {
            let pitch = ((b * 7 + j) % 50) as f64 / 10.0;
            json!({"pitch_deg": pitch, "slip": 0.03 + pitch * 0.025, "rover": format!("{b}-{j}")})
        })
        .collect();
    json!({"samples": rows})
}

/// Runs the real binary with `args`; its stdout, or a panic with stderr.
async fn travd(args: Vec<String>) -> String {
    let output = tokio::task::spawn_blocking(move || {
        std::process::Command::new(travd_binary())
            .args(&args)
            .output()
            .expect("travd runs")
    })
    .await
    .unwrap();
    assert!(
        output.status.success(),
        "travd failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout).unwrap()
}

/// The served model of `mission`'s slip once it is trained on `total`.
async fn model_on(client: &reqwest::Client, base: &str, mission: &str, total: usize) -> Value {
    // The demo's reference fits come first on a busy 2-core machine.
    let deadline = Instant::now() + Duration::from_secs(180);
    loop {
        let model = json_of(client.get(format!("{base}/v1/missions/{mission}/models/slip"))).await;
        if model["status"] == "ready" && model["trained_on"].as_u64() == Some(total as u64) {
            return model;
        }
        assert!(
            Instant::now() < deadline,
            "never trained on {total}: {model}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_backup_taken_while_a_rover_streams_restores_what_was_acknowledged_before_it() {
    travd::api::tls::install_default_provider();
    let scratch = ScratchDir::new("backup-live");
    std::fs::create_dir_all(&*scratch).unwrap();
    let client = reqwest::Client::new();
    let mut live = Server::start(&scratch.join("store"), &["--demo", "--training-jobs", "1"]);
    live.wait_up(&client).await;
    let m = json_of(
        client
            .post(format!("{}/v1/missions", live.base))
            .json(&json!({
        "name": "backed up", "indices": {"slip": {}}, "sources": ["compacted_sand", "gravel"]})),
    )
    .await;
    let mission = m["id"].as_str().unwrap().to_string();
    // A first model, persisted, then the rover at full speed: batch after
    // batch, each acknowledged total kept.
    let r = client
        .post(format!("{}/v1/missions/{mission}/samples", live.base))
        .json(&batch(0))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success());
    model_on(&client, &live.base, &mission, BATCH).await;
    let rover = Rover::start(client.clone(), live.base.clone(), mission.clone(), 1, batch);
    rover.until_acknowledged(40 * BATCH).await;
    let before = rover.acknowledged();
    let to = scratch.join("backup");
    let ops = live.ops.trim_start_matches("http://").to_string();
    let said = travd(vec![
        "backup".into(),
        "--to".into(),
        to.display().to_string(),
        "--ops".into(),
        ops,
    ])
    .await;
    let after = rover.acknowledged();
    let (batches, live_total) = rover.stop().await;
    assert!(said.starts_with("backed up to"), "{said}");
    let served = model_on(&client, &live.base, &mission, live_total).await;

    let restored_dir = scratch.join("restored");
    let said = travd(vec![
        "restore".into(),
        "--from".into(),
        to.display().to_string(),
        "--data-dir".into(),
        restored_dir.display().to_string(),
    ])
    .await;
    assert!(said.starts_with("restored"), "{said}");
    assert!(live.terminate(Duration::from_secs(30)).is_some());
    let mut restored = Server::start(&restored_dir, &["--training-jobs", "1"]);
    restored.wait_up(&client).await;
    let page = json_of(client.get(format!(
        "{}/v1/missions/{mission}/samples?limit=10000",
        restored.base
    )))
    .await;
    let total = page["total"].as_u64().unwrap() as usize;
    assert!(
        (before..=after).contains(&total),
        "restored {total} samples; {before} were acknowledged when the backup began, {after} when it ended"
    );
    assert_eq!(total % BATCH, 0, "no batch in part");
    // The first page: the samples in their order.
    let rovers: Vec<&str> = page["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["rover"].as_str().unwrap())
        .collect();
    let expected: Vec<String> = (0..rovers.len() / BATCH)
        .flat_map(|b| (0..BATCH).map(move |j| format!("{b}-{j}")))
        .collect();
    assert_eq!(rovers.len(), total.min(10_000));
    if let Some(i) = (0..rovers.len()).find(|&i| rovers[i] != expected[i]) {
        panic!("sample {i} is {:?}, not {:?}", rovers[i], expected[i]);
    }
    // The model persisted before the backup answers at once.
    let first = json_of(client.get(format!(
        "{}/v1/missions/{mission}/models/slip",
        restored.base
    )))
    .await;
    assert!(first["version"].as_u64() >= Some(1), "{first}");
    assert!(first["version"].as_u64() <= served["version"].as_u64());
    let domains = json_of(client.get(format!("{}/v1/domains", restored.base))).await;
    assert!(
        domains.as_array().is_some_and(|d| d.len() >= 2),
        "{domains}"
    );
    // And the restored service trains on to what the backup holds.
    model_on(&client, &restored.base, &mission, total).await;
    eprintln!(
        "backup: {batches} batches posted back to back; {before} samples acknowledged when the \
         backup began, {after} when it ended, {total} restored"
    );
    assert!(restored.terminate(Duration::from_secs(30)).is_some());
}

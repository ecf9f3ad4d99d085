//! PostgreSQL's backup path: `pg_dump` of the database while a rover
//! streams into travd, `pg_restore` into a new database, travd started on
//! it. `pg_dump` reads one snapshot, so every batch acknowledged before it
//! began is there and none in part, and the models come back. The
//! cluster's programs come from `TRAVD_TEST_PG_BIN` (tests/postgres/run.sh).

use std::time::{Duration, Instant};

use serde_json::{Value, json};
use travd_test_support::rover::Rover;
use travd_test_support::scratch::ScratchDir;
use travd_test_support::server::{Server, json_of};

use super::{BATCH, batch, fresh_database, sample_total};

/// Runs the cluster's `program` with `args`.
async fn pg_tool(program: &str, args: Vec<String>) {
    let bin = std::env::var("TRAVD_TEST_PG_BIN")
        .expect("TRAVD_TEST_PG_BIN names the cluster's programs: tests/postgres/run.sh sets it");
    let path = std::path::Path::new(&bin).join(program);
    let output = tokio::task::spawn_blocking(move || {
        std::process::Command::new(path)
            .args(&args)
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    assert!(
        output.status.success(),
        "{program}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

async fn model_version(client: &reqwest::Client, base: &str, mission: &str) -> Option<u64> {
    json_of(client.get(format!("{base}/v1/missions/{mission}/models/slip"))).await["version"]
        .as_u64()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs PostgreSQL: tests/postgres/run.sh"]
async fn a_pg_dump_taken_while_a_rover_streams_restores_what_was_acknowledged_before_it() {
    travd::api::tls::install_default_provider();
    let source = fresh_database("dumped").await;
    let target = fresh_database("restored").await;
    let scratch = ScratchDir::new("pg-dump");
    std::fs::create_dir_all(&*scratch).unwrap();
    let client = reqwest::Client::new();
    let mut live = Server::start(
        &scratch.join("live"),
        &["--store", &source, "--demo", "--training-jobs", "1"],
    );
    live.wait_up(&client).await;
    let m = json_of(
        client
            .post(format!("{}/v1/missions", live.base))
            .json(&json!({
        "name": "dumped", "indices": {"slip": {}}, "sources": ["compacted_sand", "gravel"]})),
    )
    .await;
    let mission = m["id"].as_str().unwrap().to_string();
    // A first model, persisted, then the rover at full speed.
    super::post_batch(&client, &live.base, &mission, 0).await;
    let deadline = Instant::now() + Duration::from_secs(60);
    while model_version(&client, &live.base, &mission).await < Some(1) {
        assert!(Instant::now() < deadline, "no first model");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let rover = Rover::start(client.clone(), live.base.clone(), mission.clone(), 1, batch);
    rover.until_acknowledged(40 * BATCH).await;
    let before = rover.acknowledged();
    let dump = scratch.join("travd.dump");
    pg_tool(
        "pg_dump",
        vec![
            "--format=custom".into(),
            format!("--file={}", dump.display()),
            source.clone(),
        ],
    )
    .await;
    let after = rover.acknowledged();
    rover.stop().await;
    // travd's own backup is the embedded store's: it points here.
    let own = client
        .get(format!("{}/backup", live.ops))
        .send()
        .await
        .unwrap();
    assert_eq!(own.status(), 409);
    let problem: Value = own.json().await.unwrap();
    assert!(
        problem["detail"]
            .as_str()
            .is_some_and(|d| d.contains("pg_dump")),
        "{problem}"
    );
    assert!(live.terminate(Duration::from_secs(30)).is_some());

    pg_tool(
        "pg_restore",
        vec![
            "--no-owner".into(),
            format!("--dbname={target}"),
            dump.display().to_string(),
        ],
    )
    .await;
    let mut restored = Server::start(
        &scratch.join("restored"),
        &["--store", &target, "--training-jobs", "1"],
    );
    restored.wait_up(&client).await;
    let total = sample_total(&client, &restored.base, &mission).await;
    assert!(
        (before..=after).contains(&total),
        "restored {total} samples; {before} were acknowledged when pg_dump began, {after} when it ended"
    );
    assert_eq!(total % BATCH, 0, "no batch in part");
    assert!(
        model_version(&client, &restored.base, &mission).await >= Some(1),
        "the model comes back"
    );
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let model = json_of(client.get(format!(
            "{}/v1/missions/{mission}/models/slip",
            restored.base
        )))
        .await;
        if model["status"] == "ready" && model["trained_on"].as_u64() == Some(total as u64) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "never trained on {total}: {model}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    eprintln!(
        "pg_dump: {before} samples acknowledged when it began, {after} when it ended, {total} restored"
    );
    assert!(restored.terminate(Duration::from_secs(30)).is_some());
}

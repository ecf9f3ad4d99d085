//! A mission deleted while its retrain runs, against the real binary: the
//! service answers 404 for everything of it at once, the retrain publishes
//! nothing, the store keeps no sample, model, job or receipt of it, and its
//! source domain can then be deleted. On the embedded store here (run by
//! `cargo test`); on PostgreSQL with two replicas through
//! tests/postgres/run.sh, where the other replica stops serving it too.

use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::server::{Server, json_of};
use crate::sse;
use travd_test_support::scratch::ScratchDir;

/// `n` samples on gentle slopes, slip growing with pitch.
fn samples(n: usize, offset: usize) -> Value {
    let rows: Vec<Value> = (0..n)
        .map(|i| {
            let pitch = ((offset + i) * 37 % 100) as f64 / 10.0;
            json!({"pitch_deg": pitch, "slip": 0.03 + pitch * 0.025 + (i % 7) as f64 * 1e-3})
        })
        .collect();
    json!({"samples": rows})
}

async fn status_of(request: reqwest::RequestBuilder) -> u16 {
    request.send().await.unwrap().status().as_u16()
}

/// Waits (at most `limit`) until `check` holds.
async fn until<F, Fut>(limit: Duration, what: &str, mut check: F)
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    let deadline = Instant::now() + limit;
    while !check().await {
        assert!(Instant::now() < deadline, "{what} within {limit:?}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// The metric `series` summed over `servers` (0 where it is absent).
async fn summed(servers: &[&Server], client: &reqwest::Client, series: &str) -> f64 {
    let mut n = 0.0;
    for server in servers {
        n += server.metric(client, series).await.unwrap_or(0.0);
    }
    n
}

/// Training jobs running now, summed over `servers`.
async fn running(servers: &[&Server], client: &reqwest::Client) -> f64 {
    summed(servers, client, "travd_training_jobs{state=\"running\"}").await
}

/// Creates a mission on `a`, trains it, starts a long retrain, deletes the
/// mission while it runs, and checks every answer of every server in
/// `all`; returns the mission's id once every server's training is idle,
/// and how many retrains the deletion stopped.
async fn delete_during_retrain(
    a: &Server,
    all: &[&Server],
    client: &reqwest::Client,
) -> (String, f64) {
    // Every demo domain a source: a retrain on 400 samples (the most a
    // mission uses) takes seconds, so the deletion surely lands inside it.
    let m = json_of(client.post(format!("{}/v1/missions", a.base)).json(&json!({
        "name": "deleted mid-retrain", "indices": {"slip": {}}})))
    .await;
    let id = m["id"].as_str().unwrap().to_string();
    let samples_url = format!("{}/v1/missions/{id}/samples", a.base);
    let first = json_of(
        client
            .post(&samples_url)
            .header("Idempotency-Key", "rover/1")
            .json(&samples(30, 0)),
    )
    .await;
    assert_eq!(first["total"], 30, "{first}");
    let model_url = format!("{}/v1/missions/{id}/models/slip", a.base);
    until(Duration::from_secs(120), "a first model", || async {
        json_of(client.get(&model_url)).await["version"].as_u64() >= Some(1)
    })
    .await;
    // While the mission lives its sources are not deletable.
    let bedrock = format!("{}/v1/domains/bedrock", a.base);
    assert_eq!(status_of(client.delete(&bedrock)).await, 409);
    // The library's reference fits done first, so the job seen running
    // next is the mission's retrain.
    until(
        Duration::from_secs(300),
        "the reference fits done",
        || async {
            running(all, client).await == 0.0
                && summed(all, client, "travd_training_jobs{state=\"queued\"}").await == 0.0
        },
    )
    .await;
    let more = json_of(client.post(&samples_url).json(&samples(370, 30))).await;
    assert_eq!(more["total"], 400, "{more}");
    let mut events = client
        .get(format!(
            "{}/v1/missions/{id}/events",
            all[all.len() - 1].base
        ))
        .timeout(Duration::from_secs(120))
        .send()
        .await
        .unwrap();
    let mut buffer = String::new();
    sse::next_event(&mut events, &mut buffer, "ready").await;
    // The mission's retrain itself under way (a job the trainer counts as
    // running may still wait for a pool thread, or be another's).
    until(Duration::from_secs(60), "the retrain running", || async {
        summed(all, client, "travd_mission_retrains_running").await >= 1.0
    })
    .await;
    let deleted = client
        .delete(format!("{}/v1/missions/{id}", a.base))
        .send()
        .await
        .unwrap();
    assert_eq!(deleted.status(), 204);
    let gone = sse::next_event(&mut events, &mut buffer, "deleted").await;
    assert_eq!(gone["mission"], id.as_str(), "{gone}");
    // Every server answers 404 for every part of it, the same key's retry
    // included (its receipt went with it).
    for s in all {
        let base = &s.base;
        until(
            Duration::from_secs(10),
            "the deletion seen on every replica",
            || async { status_of(client.get(format!("{base}/v1/missions/{id}"))).await == 404 },
        )
        .await;
        for url in [
            format!("{base}/v1/missions/{id}/samples"),
            format!("{base}/v1/missions/{id}/models/slip"),
            format!("{base}/v1/missions/{id}/curve"),
        ] {
            assert_eq!(status_of(client.get(&url)).await, 404, "{url}");
        }
        let retry = client
            .post(format!("{base}/v1/missions/{id}/samples"))
            .header("Idempotency-Key", "rover/1")
            .json(&samples(30, 0));
        assert_eq!(status_of(retry).await, 404);
        let listed = json_of(client.get(format!("{base}/v1/missions"))).await;
        assert!(
            listed
                .as_array()
                .unwrap()
                .iter()
                .all(|m| m["id"] != id.as_str()),
            "{listed}"
        );
    }
    assert_eq!(
        status_of(client.delete(format!("{}/v1/missions/{id}", a.base))).await,
        404
    );
    // The retrain stops at its next checkpoint and publishes nothing.
    until(Duration::from_secs(20), "the retrain's end", || async {
        running(all, client).await == 0.0
    })
    .await;
    let cancelled = summed(all, client, "travd_training_cancelled_total").await;
    assert!(cancelled <= 1.0, "one retrain at most was stopped");
    for s in all {
        let model = format!("{}/v1/missions/{id}/models/slip", s.base);
        assert_eq!(status_of(client.get(&model)).await, 404);
    }
    // Its source domain is free now.
    assert_eq!(status_of(client.delete(&bedrock)).await, 204);
    (id, cancelled)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_mission_deleted_mid_retrain_leaves_nothing_in_the_embedded_store() {
    travd::api::tls::install_default_provider();
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(30))
        .build()
        .unwrap();
    let dir = ScratchDir::new("delete-mid-retrain");
    let mut server = Server::start(&dir, &["--demo", "--training-jobs", "1"]);
    server.wait_up(&client).await;
    let (id, cancelled) = delete_during_retrain(&server, &[&server], &client).await;
    // One server, its reference fits done: the job running at the
    // deletion was the mission's retrain, and the deletion stopped it.
    assert_eq!(cancelled, 1.0, "the deletion stopped the running retrain");
    assert!(server.terminate(Duration::from_secs(30)).is_some());
    drop(server);
    // Every key the store holds, read with the store's own database: none
    // is the mission's (a record, a block, a count, a receipt or a model
    // all start with its id and a byte below any name character).
    let db = sled::open(&*dir).unwrap();
    let mut keys = 0;
    for name in db.tree_names() {
        for kv in db.open_tree(&name).unwrap().iter() {
            let key = kv.unwrap().0;
            keys += 1;
            let own = key.starts_with(id.as_bytes()) && key.get(id.len()).is_none_or(|b| *b < b'0');
            assert!(
                !own,
                "tree {:?} keeps {:?}",
                String::from_utf8_lossy(&name),
                key
            );
        }
    }
    assert!(keys > 20, "the store was read ({keys} keys)");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs PostgreSQL: tests/postgres/run.sh"]
async fn a_mission_deleted_mid_retrain_leaves_nothing_on_postgres_and_both_replicas_drop_it() {
    travd::api::tls::install_default_provider();
    let url = super::fresh_database("deletion").await;
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(30))
        .build()
        .unwrap();
    let (dir_a, dir_b) = (ScratchDir::new("delete-a"), ScratchDir::new("delete-b"));
    let mut a = Server::start(&dir_a, &["--store", &url, "--demo", "--training-jobs", "1"]);
    a.wait_up(&client).await;
    let mut b = Server::start(&dir_b, &["--store", &url, "--training-jobs", "1"]);
    b.wait_up(&client).await;
    // Replicas may take up each other's queued reference jobs at any
    // time, so the job seen running may be one of those: the deletion
    // then lands before the mission's retrain, which finds nothing.
    let (id, _) = delete_during_retrain(&a, &[&a, &b], &client).await;
    let owner = id.clone();
    let left: Vec<(String, i64)> = super::query(&url, move |c| {
        [
            "SELECT count(*) FROM missions WHERE id = $1",
            "SELECT count(*) FROM sample_owners WHERE kind = 'mission' AND owner = $1",
            "SELECT count(*) FROM sample_blocks WHERE kind = 'mission' AND owner = $1",
            "SELECT count(*) FROM receipts WHERE kind = 'mission' AND owner = $1",
            "SELECT count(*) FROM mission_models WHERE mission = $1",
            "SELECT count(*) FROM model_versions WHERE mission = $1",
            "SELECT count(*) FROM training_jobs WHERE job LIKE 'mission/' || $1 || '/%'",
        ]
        .into_iter()
        .map(|sql| (sql.to_string(), c.query_one(sql, &[&owner]).unwrap().get(0)))
        .collect()
    })
    .await;
    for (sql, n) in &left {
        assert_eq!(*n, 0, "{sql}");
    }
    let (bedrock, others): (i64, i64) = super::query(&url, |c| {
        let r = c
            .query_one(
                "SELECT count(*) FILTER (WHERE name = 'bedrock'), count(*) FILTER (WHERE name <> 'bedrock') FROM domains",
                &[],
            )
            .unwrap();
        (r.get(0), r.get(1))
    })
    .await;
    assert_eq!(bedrock, 0, "the freed source deleted");
    assert!(others >= 3, "the other sources kept: {others}");
}

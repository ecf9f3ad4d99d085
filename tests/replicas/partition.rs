//! A replica cut off from the database while it holds a retrain: its
//! lease runs out, the other replica takes the job over and publishes, and
//! when the partition heals the first one's late write, held by the
//! partition since it was sent, is refused by the fencing token. Versions never fork, and the healed replica serves the
//! other's version. Replica A reaches PostgreSQL through a TCP fault proxy
//! on loopback (part of the test code); B connects directly.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use serde_json::json;
use travd_test_support::fault_proxy::FaultProxy;
use travd_test_support::scratch::ScratchDir;
use travd_test_support::server::{Server, json_of};

use super::{fresh_database, post_batch, query, sample_total, until_trained_on, watch_on};

/// Text of the fencing check that opens a model write (the first bytes of
/// the write a replica sends).
const FENCE_CHECK: &[u8] = b"AND epoch = $3";

/// The database's address in `url` (`postgres://user@host:port/db`).
fn database_address(url: &str) -> SocketAddr {
    let config: r2d2_postgres::postgres::Config = url.parse().unwrap();
    let host = match &config.get_hosts()[0] {
        r2d2_postgres::postgres::config::Host::Tcp(h) => h.clone(),
        other => panic!("the test server is on TCP, not {other:?}"),
    };
    format!("{host}:{}", config.get_ports()[0]).parse().unwrap()
}

/// Who wrote each version of the mission's slip model, in order.
async fn writers(url: &str, mission: &str) -> Vec<(i64, String)> {
    let mission = mission.to_string();
    query(url, move |c| {
        c.query(
            "SELECT version, written_by FROM model_versions WHERE mission = $1 AND index = 'slip' \
             ORDER BY version",
            &[&mission],
        )
        .unwrap()
        .iter()
        .map(|r| (r.get(0), r.get(1)))
        .collect()
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "needs PostgreSQL: tests/postgres/run.sh"]
async fn a_replica_cut_off_past_its_lease_cannot_publish_once_another_took_its_job() {
    travd::api::tls::install_default_provider();
    let url = fresh_database("partition").await;
    let database = database_address(&url);
    let proxy = FaultProxy::start(database).await;
    let through_proxy = url.replace(&database.to_string(), &proxy.addr.to_string());
    let (dir_a, dir_b) = (ScratchDir::new("cut-a"), ScratchDir::new("cut-b"));
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(60))
        .build()
        .unwrap();
    let mut a = Server::start(
        &dir_a,
        &["--store", &through_proxy, "--demo", "--training-jobs", "1"],
    );
    a.wait_up(&client).await;
    let mut b = Server::start(&dir_b, &["--store", &url, "--training-jobs", "1"]);
    b.wait_up(&client).await;
    let m = json_of(client.post(format!("{}/v1/missions", a.base)).json(&json!({
        "name": "partition", "indices": {"slip": {}},
        "sources": ["compacted_sand", "small_rocks", "gravel", "bedrock"]})))
    .await;
    let mission = m["id"].as_str().unwrap().to_string();
    let mut watch = watch_on(b.grpc.clone(), mission.clone());
    let mut seen = Vec::new();
    let b_is = format!("/{}/", b.child.id());
    let mut next = 0;
    // A batch to A, and the link cut the moment A sends the write of the
    // model it trained (its fencing check is the first statement of it);
    // a retrain B claimed first is tried again with the next batch.
    let cut_at = 'attempts: {
        for _ in 0..10 {
            proxy.cut_when_sent(FENCE_CHECK);
            let total = post_batch(&client, &a.base, &mission, next).await;
            next += 1;
            let started = Instant::now();
            while started.elapsed() < Duration::from_secs(30) && !proxy.is_cut() {
                if let Ok(Some((version, trained_on))) =
                    tokio::time::timeout(Duration::from_millis(20), watch.recv()).await
                {
                    if seen.last() != Some(&version) {
                        seen.push(version);
                    }
                    if trained_on as usize == total {
                        break;
                    }
                }
            }
            if !proxy.is_cut() {
                proxy.disarm();
                continue;
            }
            let cut = Instant::now();
            // B takes the job over once A's lease runs out, and publishes.
            until_trained_on(&mut watch, total, &mut seen, Duration::from_secs(90)).await;
            let newest = writers(&url, &mission).await.pop().unwrap();
            assert!(
                newest.1.contains(&b_is),
                "B wrote the newest version: {newest:?}"
            );
            break 'attempts (cut, total, newest.0);
        }
        panic!("replica A never sent a model write of its own");
    };
    let (cut, total, b_version) = cut_at;
    let taken_over = cut.elapsed();
    proxy.restore();

    // A hears of B's version and serves it; its own late write was refused.
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let served =
            json_of(client.get(format!("{}/v1/missions/{mission}/models/slip", a.base))).await;
        if served["version"].as_i64() == Some(b_version) {
            assert_eq!(
                served["trained_on"].as_u64(),
                Some(total as u64),
                "{served}"
            );
            break;
        }
        assert!(
            Instant::now() < deadline,
            "A never served B's version: {served}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let log_of_a = dir_a.as_os_str().to_string_lossy().to_string() + ".log";
    let deadline = Instant::now() + Duration::from_secs(30);
    while !std::fs::read_to_string(&log_of_a)
        .unwrap_or_default()
        .contains("lost the job while it trained")
    {
        assert!(
            Instant::now() < deadline,
            "A's late write was never refused; its log:\n{}",
            std::fs::read_to_string(&log_of_a).unwrap_or_default()
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let written = writers(&url, &mission).await;
    let versions: Vec<i64> = written.iter().map(|w| w.0).collect();
    assert_eq!(
        versions,
        (1..=versions.len() as i64).collect::<Vec<_>>(),
        "every version written once, none skipped: {written:?}"
    );
    assert_eq!(
        versions.last(),
        Some(&b_version),
        "no version after B's: {written:?}"
    );
    assert!(
        seen.windows(2).all(|w| w[0] < w[1]),
        "versions go up on B: {seen:?}"
    );
    let count = sample_total(&client, &b.base, &mission).await;
    assert_eq!(count, total, "every acknowledged sample is there");
    eprintln!(
        "partition: A cut off holding the retrain of {total} samples; B published version \
         {b_version} {:.1} s after the cut; A's late write refused by the fence, A serves \
         version {b_version}; versions {versions:?}, each written once",
        taken_over.as_secs_f64()
    );
    for server in [&mut a, &mut b] {
        assert!(server.terminate(Duration::from_secs(30)).is_some());
    }
}

//! Last pages of a mission's samples read from replica B while a rover
//! appends through replica A, on PostgreSQL: each page describes one state
//! of the mission (its samples run up to its total, and it has a `next`
//! exactly when samples lie beyond it).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use serde_json::{Value, json};
use travd_test_support::pages::{assert_whole_page, last_page_query};
use travd_test_support::scratch::ScratchDir;
use travd_test_support::server::{Server, json_of};

use super::{fresh_database, post_batch};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs PostgreSQL: tests/postgres/run.sh"]
async fn last_pages_read_on_one_replica_while_another_appends_are_never_torn() {
    travd::api::tls::install_default_provider();
    let url = fresh_database("pages").await;
    let (dir_a, dir_b) = (ScratchDir::new("pages-a"), ScratchDir::new("pages-b"));
    let client = reqwest::Client::new();
    let mut a = Server::start(&dir_a, &["--store", &url, "--demo", "--training-jobs", "1"]);
    a.wait_up(&client).await;
    let mut b = Server::start(&dir_b, &["--store", &url, "--training-jobs", "1"]);
    b.wait_up(&client).await;
    let m = json_of(client.post(format!("{}/v1/missions", a.base)).json(&json!({
        "name": "paged", "indices": {"slip": {}}, "sources": ["compacted_sand"]})))
    .await;
    let mission = m["id"].as_str().unwrap().to_string();
    let appending = Arc::new(AtomicBool::new(true));
    let rover = {
        let (client, base, mission, appending) = (
            client.clone(),
            a.base.clone(),
            mission.clone(),
            appending.clone(),
        );
        tokio::spawn(async move {
            let mut b = 0;
            while appending.load(Ordering::Relaxed) {
                post_batch(&client, &base, &mission, b).await;
                b += 1;
            }
            b
        })
    };
    let samples = format!("{}/v1/missions/{mission}/samples", b.base);
    let limit = 1000;
    let mut last_total = 0u64;
    for _ in 0..1000 {
        let (query, after) = last_page_query(last_total, limit);
        let page: Value = json_of(client.get(format!("{samples}{query}"))).await;
        last_total = assert_whole_page(&page, after, limit, last_total);
    }
    appending.store(false, Ordering::Relaxed);
    let batches = rover.await.unwrap();
    assert!(batches > 10, "{batches} batches landed during the reads");
    eprintln!(
        "pages: 1,000 last pages read on B while {batches} batches landed through A, none torn"
    );
    for server in [&mut a, &mut b] {
        assert!(server.terminate(Duration::from_secs(30)).is_some());
    }
}

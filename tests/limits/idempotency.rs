//! Retries: a batch posted again under its key is acknowledged again and
//! stored once, also across a kill of the server between the two posts.

use reqwest::Method;
use serde_json::{Value, json};
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;

use crate::server::Server;
use crate::{fresh_dir, grpc_channel, mission_on, send};

async fn post_keyed(server: &Server, mission: &str, key: &str, body: &Value) -> (u16, bool, Value) {
    let r = reqwest::Client::new()
        .post(format!("{}/v1/missions/{mission}/samples", server.base))
        .header("idempotency-key", key)
        .json(body)
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    let flagged = r.headers().get("idempotent-replayed").is_some();
    (status, flagged, r.json().await.unwrap())
}

#[tokio::test]
async fn a_batch_posted_twice_under_one_key_is_stored_once_even_across_a_kill() {
    travd::api::tls::install_default_provider();
    let client = reqwest::Client::new();
    let dir = fresh_dir("idempotency");
    let mut server = Server::start(&dir, &[]);
    server.wait_up(&client).await;
    let mission = mission_on(&server, &client, "gravel").await;
    let batch = json!({"samples": [
        {"pitch_deg": 4.0, "slip": 0.1}, {"pitch_deg": 5.0, "slip": 0.15},
    ]});
    let (status, flagged, first) = post_keyed(&server, &mission, "rover-1/0001", &batch).await;
    assert_eq!((status, flagged), (200, false), "{first}");
    assert_eq!(first, json!({"accepted": 2, "total": 2, "replayed": false}));
    // SIGKILL: the reply was sent, so the batch is durable; the client
    // never saw it (say) and retries against the restarted server.
    drop(server);
    let mut server = Server::start(&dir, &[]);
    server.wait_up(&client).await;
    let (status, flagged, again) = post_keyed(&server, &mission, "rover-1/0001", &batch).await;
    assert_eq!((status, flagged), (200, true), "{again}");
    assert_eq!(again, json!({"accepted": 2, "total": 2, "replayed": true}));
    let other = json!({"samples": [{"pitch_deg": 6.0, "slip": 0.2}]});
    let (status, _, problem) = post_keyed(&server, &mission, "rover-1/0001", &other).await;
    assert_eq!(status, 409, "another batch under a used key: {problem}");
    let (status, _, problem) = post_keyed(&server, &mission, "bad key", &other).await;
    assert_eq!(status, 400, "{problem}");
    assert_eq!(problem["field"], "idempotency-key");
    // gRPC: the same with batch_id, and the two transports share keys.
    let mut missions = MissionsClient::new(grpc_channel(&server).await);
    let request = || pb::AppendSamplesRequest {
        mission_id: mission.clone(),
        samples: vec![pb::Sample {
            pitch_deg: 7.0,
            slip: Some(0.3),
            ..Default::default()
        }],
        batch_id: "rover-1/0002".into(),
    };
    let first = missions
        .append_samples(request())
        .await
        .unwrap()
        .into_inner();
    assert_eq!((first.total, first.replayed), (3, false));
    let again = missions
        .append_samples(request())
        .await
        .unwrap()
        .into_inner();
    assert_eq!((again.accepted, again.total, again.replayed), (1, 3, true));
    let (_, stored) = send(
        &client,
        Method::GET,
        format!("{}/v1/missions/{mission}/samples", server.base),
        None,
    )
    .await;
    assert_eq!(stored["total"], 3, "each batch once: {stored}");
    eprintln!("a keyed batch posted twice around a SIGKILL: stored once (total 3 after 5 posts)");
}

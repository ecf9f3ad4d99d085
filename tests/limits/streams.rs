//! Streams: watchers that leave take their task with them, and an idle
//! client stream cannot hold up a shutdown.

use std::time::Duration;

use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;

use crate::{grpc_channel, mission_on, started};

const TASKS: &str = "travd_runtime_alive_tasks";

#[tokio::test]
async fn ten_thousand_dropped_watchers_leave_the_task_count_where_it_was() {
    let (server, client) = started("watchers", &[]).await;
    let mission = mission_on(&server, &client, "gravel").await;
    let channel = grpc_channel(&server).await;
    let before = server.metric(&client, TASKS).await.unwrap();
    let mut workers = Vec::new();
    for _ in 0..16 {
        let mut missions = MissionsClient::new(channel.clone());
        let mission = mission.clone();
        workers.push(tokio::spawn(async move {
            for _ in 0..625 {
                let request = pb::ModelRequest {
                    mission_id: mission.clone(),
                    index: "slip".into(),
                    with_data: false,
                };
                let mut stream = missions.watch_model(request).await.unwrap().into_inner();
                // The current model arrives, then the watcher leaves.
                assert!(stream.message().await.unwrap().is_some());
            }
        }));
    }
    for worker in workers {
        worker.await.unwrap();
    }
    // The server sees each reset stream a moment after the client drops it.
    let mut after = f64::MAX;
    for _ in 0..100 {
        after = server.metric(&client, TASKS).await.unwrap();
        if after <= before + 8.0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    eprintln!("10,000 watchers opened and dropped: tasks {before} -> {after}");
    assert!(after <= before + 8.0, "tasks {before} -> {after}");
}

#[tokio::test]
async fn sigterm_with_an_idle_sample_stream_exits_within_the_grace_period() {
    let (mut server, client) = started("idle-stream", &["--grace-s", "2"]).await;
    let mission = mission_on(&server, &client, "gravel").await;
    let mut missions = MissionsClient::new(grpc_channel(&server).await);
    // One message opens the stream, then the rover goes quiet.
    let (tx, rx) = tokio::sync::mpsc::channel(1);
    let sample = pb::Sample {
        pitch_deg: 5.0,
        slip: Some(0.1),
        ..Default::default()
    };
    tx.send(pb::AppendSamplesRequest {
        mission_id: mission,
        samples: vec![sample],
        batch_id: String::new(),
    })
    .await
    .unwrap();
    let call = tokio::spawn(async move {
        missions
            .stream_samples(tokio_stream::wrappers::ReceiverStream::new(rx))
            .await
    });
    tokio::time::sleep(Duration::from_millis(300)).await;
    let exited = tokio::task::spawn_blocking(move || {
        let exited = server.terminate(Duration::from_secs(20));
        (exited, server)
    })
    .await
    .unwrap();
    let took = exited.0.expect("travd exits after SIGTERM");
    eprintln!("SIGTERM with an idle stream open: exited after {took:?} (grace 2 s)");
    assert!(took < Duration::from_millis(3500), "{took:?}");
    let status = call.await.unwrap().unwrap_err();
    assert!(
        matches!(
            status.code(),
            tonic::Code::Unavailable | tonic::Code::Unknown | tonic::Code::Cancelled
        ),
        "{status:?}"
    );
    drop(tx);
}

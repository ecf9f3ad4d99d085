//! The gRPC API over a real socket: health, reflection, client streaming of
//! samples, WatchModel and Predict.

use std::time::Duration;

use tokio_stream::StreamExt;
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;

use crate::helpers::{demo_rows, fresh_dir, spawn_app};

fn to_pb(v: &serde_json::Value) -> pb::Sample {
    pb::Sample {
        domain: v["domain"].as_str().unwrap_or_default().into(),
        pitch_deg: v["pitch_deg"].as_f64().unwrap(),
        roll_deg: v["roll_deg"].as_f64(),
        roughness_m: None,
        slip: v["slip"].as_f64(),
        power_w: v["power_w"].as_f64(),
        rover: "rover-7".into(),
        time: String::new(),
    }
}

#[tokio::test]
async fn rover_streams_samples_and_watches_the_model_arrive() {
    let dir = fresh_dir("grpc");
    let mut app = spawn_app(dir.clone(), true).await;
    let grpc = app.app.as_ref().unwrap().grpc;
    let channel = tonic::transport::Endpoint::from_shared(format!("http://{grpc}"))
        .unwrap()
        .connect()
        .await
        .unwrap();

    let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
    let status = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: "travd.v1.Missions".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        status.status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );

    use tonic_reflection::pb::v1::{
        ServerReflectionRequest, server_reflection_client::ServerReflectionClient,
        server_reflection_request::MessageRequest, server_reflection_response::MessageResponse,
    };
    let mut reflection = ServerReflectionClient::new(channel.clone());
    let request = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut replies = reflection
        .server_reflection_info(tokio_stream::iter(vec![request]))
        .await
        .unwrap()
        .into_inner();
    let Some(Ok(reply)) = replies.next().await else {
        panic!("no reflection reply")
    };
    let Some(MessageResponse::ListServicesResponse(list)) = reply.message_response else {
        panic!("not a service list")
    };
    let mut names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    names.sort();
    // Every service served, health included.
    assert_eq!(
        names,
        [
            "grpc.health.v1.Health",
            "grpc.reflection.v1.ServerReflection",
            "travd.v1.Domains",
            "travd.v1.Missions"
        ],
    );

    let mut missions = MissionsClient::new(channel);
    let mission = missions
        .create_mission(pb::CreateMissionRequest {
            name: "gravel traverse".into(),
            sources: Some(pb::SourceList {
                names: vec![
                    "compacted_sand".into(),
                    "small_rocks".into(),
                    "gravel".into(),
                    "bedrock".into(),
                ],
            }),
            indices: vec![pb::IndexSettings {
                index: "slip".into(),
                lambda_threshold: Some(0.5),
                learning: None,
            }],
            seed: 1,
            features: Vec::new(),
        })
        .await
        .unwrap()
        .into_inner();
    let bad = missions
        .create_mission(pb::CreateMissionRequest {
            name: "x".into(),
            sources: Some(pb::SourceList {
                names: vec!["nope".into()],
            }),
            indices: vec![],
            seed: 0,
            features: Vec::new(),
        })
        .await
        .unwrap_err();
    assert_eq!(bad.code(), tonic::Code::NotFound);

    let mut watch = missions
        .watch_model(pb::ModelRequest {
            mission_id: mission.id.clone(),
            index: "slip".into(),
            with_data: false,
        })
        .await
        .unwrap()
        .into_inner();
    let first = watch.next().await.unwrap().unwrap();
    assert_eq!(first.version, 0);

    let rows = demo_rows("gravel_with_sand", 6.0);
    let batches: Vec<pb::AppendSamplesRequest> = rows
        .chunks(10)
        .map(|c| pb::AppendSamplesRequest {
            batch_id: String::new(),
            mission_id: mission.id.clone(),
            samples: c.iter().map(to_pb).collect(),
        })
        .collect();
    let reply = missions
        .stream_samples(tokio_stream::iter(batches))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(reply.accepted as usize, rows.len());
    assert_eq!(reply.total as usize, rows.len());

    // The watcher sees the trained version arrive.
    let ready = tokio::time::timeout(Duration::from_secs(120), async {
        loop {
            let m = watch.next().await.expect("stream open").expect("model");
            if m.status == "ready" {
                return m;
            }
        }
    })
    .await
    .expect("a ready model within 2 minutes");
    let detail = ready.detail.as_ref().expect("a typed model");
    assert!(ready.version >= 1 && !detail.components.is_empty());
    assert!(
        ready.export_json.is_empty(),
        "the JSON export only with_data"
    );

    let p = missions
        .predict(pb::PredictRequest {
            mission_id: mission.id.clone(),
            index: "slip".into(),
            x: vec![pb::Point { x: vec![15.0] }],
            y_threshold: None,
            components: true,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let point = &p.points[0];
    assert!(point.interval95_lower < point.mean && point.mean < point.interval95_upper);
    let w: f64 = point.components.iter().map(|c| c.weight).sum();
    assert!((w - 1.0).abs() < 1e-12);
    let summary = missions
        .predict(pb::PredictRequest {
            mission_id: mission.id.clone(),
            index: "slip".into(),
            x: vec![pb::Point { x: vec![15.0] }],
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let mut without = p.clone();
    without.points[0].components.clear();
    assert_eq!(
        summary, without,
        "unasked, only the components are left out"
    );
    let missing = missions
        .predict(pb::PredictRequest {
            mission_id: "m0".into(),
            index: "slip".into(),
            x: vec![],
            y_threshold: None,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(missing.code(), tonic::Code::NotFound);
    app.stop().await;
}

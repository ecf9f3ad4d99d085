//! Raw telemetry streamed to a running server over gRPC: windowed on the
//! fly, stored as the mission's samples (with the roll and roughness the
//! point clouds give), and a pitch + roll model trained on them.

use travd::api::grpc::record_to;
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;
use travd::processing::VehicleProfile;
use travd::processing::synthetic::Traverse;

use crate::helpers::{fresh_dir, grpc_channel, spawn_app};

const PROFILE: &str = include_str!("../../data/example/rover.toml");

fn climb(pitch: f64, actual: f64, seed: u64, origin: [f64; 3]) -> Traverse {
    Traverse {
        pitch_deg: pitch,
        roll_deg: 1.0,
        yaw_deg: 45.0,
        wheel_speed: 0.2,
        actual_speed: actual,
        duration_s: 8.0,
        point_noise_m: 0.01,
        points_per_cloud: 2000,
        motors: vec![(24.0, 1.0 + pitch / 10.0), (24.0, 1.2 + pitch / 10.0)],
        seed,
        origin,
    }
}

#[tokio::test]
async fn streamed_telemetry_becomes_samples_and_a_model() {
    let dir = fresh_dir("telemetry");
    let mut app = spawn_app(dir.clone(), true).await;
    let mut missions = MissionsClient::new(grpc_channel(&app).await);
    let mission = missions
        .create_mission(pb::CreateMissionRequest {
            name: "raw telemetry".into(),
            sources: Some(pb::SourceList {
                names: vec!["gravel".into(), "bedrock".into(), "rough_sand".into()],
            }),
            indices: vec![pb::IndexSettings {
                index: "slip".into(),
                lambda_threshold: None,
                learning: None,
            }],
            seed: 0,
            features: vec!["pitch_deg".into(), "roll_deg".into()],
        })
        .await
        .unwrap()
        .into_inner();
    // What a query point carries, in its order.
    assert_eq!(mission.features, ["pitch_deg", "roll_deg"]);
    let profile = VehicleProfile::from_toml(PROFILE).unwrap();
    // Two climbs 10 s apart on two slopes: the windows between them have
    // no data.
    let mut records = climb(2.0, 0.19, 1, [0.0; 3]).records(&profile, 0.0);
    records.extend(climb(4.5, 0.17, 2, [40.0, -15.0, 3.0]).records(&profile, 18.0));
    let mut messages: Vec<pb::TelemetryMessage> = records
        .chunks(40)
        .map(|c| pb::TelemetryMessage {
            records: c.iter().map(record_to).collect(),
            ..Default::default()
        })
        .collect();
    messages[0].mission_id = mission.id.clone();
    messages[0].vehicle_toml = PROFILE.into();
    messages[0].domain = "crater_floor".into();
    let reply = missions
        .stream_telemetry(tokio_stream::iter(messages))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(reply.samples, 16, "{reply:?}");
    assert_eq!(reply.total, 16);
    assert_eq!(reply.windows, 26, "8 + 10 without data + 8: {reply:?}");
    assert_eq!(reply.skipped.get("gap"), Some(&10), "{reply:?}");

    let (_, samples) = app
        .get(&format!("/v1/missions/{}/samples", mission.id))
        .await;
    let samples = samples["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 16);
    for s in samples {
        assert_eq!(s["domain"], "crater_floor");
        assert_eq!(s["rover"], "example-rover");
        let pitch = s["pitch_deg"].as_f64().unwrap();
        assert!(
            (pitch - 2.0).abs() < 1.0 || (pitch - 4.5).abs() < 1.0,
            "{pitch}"
        );
        // The traverses' roll is 1 degree; the plane fit recovers it.
        let roll = s["roll_deg"].as_f64().unwrap();
        assert!((roll - 1.0).abs() < 1.0, "{roll}");
        assert!(s["roughness_m"].as_f64().unwrap() >= 0.0);
    }
    let model = app.wait_trained_on(&mission.id, "slip", 16).await;
    assert!(model["version"].as_u64().unwrap() >= 1);
    assert_eq!(
        model["model"]["features"],
        serde_json::json!(["pitch_deg", "roll_deg"])
    );
    let (status, p) = app
        .post(
            &format!("/v1/missions/{}/predict", mission.id),
            &serde_json::json!({"index": "slip", "x": [[3.0, 1.0]]}),
        )
        .await;
    assert_eq!(status, 200, "{p}");

    // A stream must start with its mission and a valid profile.
    let bad = missions
        .stream_telemetry(tokio_stream::iter(vec![pb::TelemetryMessage {
            mission_id: mission.id.clone(),
            vehicle_toml: "name = \"x\"".into(),
            ..Default::default()
        }]))
        .await
        .unwrap_err();
    assert_eq!(bad.code(), tonic::Code::InvalidArgument);
    assert!(bad.message().contains("vehicle profile"), "{bad}");
    app.stop().await;
}

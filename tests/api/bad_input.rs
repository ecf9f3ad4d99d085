//! Bad input over both transports: the right status, a problem+json (or
//! gRPC status) that says what to fix, and nothing stored.

use serde_json::{Value, json};
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;

use crate::helpers::{TestApp, assert_schema, fresh_dir, grpc_channel, openapi, spawn_app};

async fn count(app: &TestApp, path: &str) -> usize {
    let (status, v) = app.get(path).await;
    assert_eq!(status, 200, "{v}");
    v["samples"].as_array().unwrap().len()
}

/// Posts raw bytes and returns the status, content type and body.
async fn post_raw(
    app: &TestApp,
    path: &str,
    content_type: &str,
    body: Vec<u8>,
) -> (u16, String, Value) {
    let r = app
        .client
        .post(format!("{}{path}", app.base))
        .header("content-type", content_type)
        .body(body)
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    let ctype = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    (status, ctype, r.json().await.unwrap_or(Value::Null))
}

#[tokio::test]
async fn bad_input_is_refused_with_the_right_error_and_nothing_is_stored() {
    let doc = openapi();
    let dir = fresh_dir("bad-input");
    let mut app = spawn_app(dir.clone(), true).await;
    let (status, m) = app
        .post(
            "/v1/missions",
            &json!({"name": "probe", "sources": ["gravel", "bedrock"], "indices": {"slip": {}}}),
        )
        .await;
    assert_eq!(status, 201, "{m}");
    let id = m["id"].as_str().unwrap().to_string();
    let samples = format!("/v1/missions/{id}/samples");
    let good = "domain,pitch_deg,slip\nsite,1.0,0.05\nsite,2.0,0.07\nsite,3.0,0.1\n";
    let (status, _, _) = post_raw(&app, &samples, "text/csv", good.into()).await;
    assert_eq!(status, 200);
    let stored = count(&app, &samples).await;
    let library = count(&app, "/v1/domains/gravel/samples").await;

    // (what, content type, endpoint, body, status, what the detail says)
    type Case = (
        &'static str,
        &'static str,
        &'static str,
        Vec<u8>,
        u16,
        &'static str,
    );
    let cases: Vec<Case> = vec![
        (
            "NaN in CSV",
            "text/csv",
            "samples",
            b"domain,pitch_deg,slip\nsite,4.0,0.1\nsite,5.0,NaN\n".to_vec(),
            400,
            "not a finite number",
        ),
        (
            "infinite JSON number",
            "application/json",
            "samples",
            br#"{"samples":[{"pitch_deg":4.0,"slip":1e999}]}"#.to_vec(),
            400,
            "out of range",
        ),
        (
            "malformed CSV",
            "text/csv",
            "samples",
            b"domain,pitch_deg,slip\nsite,4.0,0.1\nsite,5.0\n".to_vec(),
            400,
            "line 3",
        ),
        (
            "unknown CSV column",
            "text/csv",
            "samples",
            b"domain,pitch,slip\nsite,4.0,0.1\n".to_vec(),
            400,
            "pitch",
        ),
        (
            "not JSON",
            "application/json",
            "samples",
            b"{samples: [".to_vec(),
            400,
            "samples",
        ),
        (
            "pitch out of range",
            "application/json",
            "samples",
            br#"{"samples":[{"pitch_deg":95,"slip":0.1}]}"#.to_vec(),
            400,
            "pitch_deg",
        ),
        (
            "no index value",
            "application/json",
            "samples",
            br#"{"samples":[{"pitch_deg":5}]}"#.to_vec(),
            400,
            "neither slip nor power_w",
        ),
        (
            "oversized body",
            "text/csv",
            "samples",
            vec![b'1'; 17 * 1024 * 1024],
            413,
            "bytes",
        ),
        (
            "wrong dimension",
            "application/json",
            "predict",
            br#"{"index":"slip","x":[[5.0, 1.0]]}"#.to_vec(),
            400,
            "query point 0 has 2 values",
        ),
        (
            "more coordinates than a point takes",
            "application/json",
            "predict",
            format!(r#"{{"index":"slip","x":[[5.0], {:?}]}}"#, vec![1.0; 17]).into_bytes(),
            400,
            "x[1]: the JSON body does not decode: more than 16 elements (at most 16)",
        ),
        (
            "unknown index",
            "application/json",
            "predict",
            br#"{"index":"slipp","x":[[5.0]]}"#.to_vec(),
            400,
            "slipp",
        ),
        (
            "unknown field",
            "application/json",
            "predict",
            br#"{"index":"slip","x":[[5.0]],"y_treshold":0.5}"#.to_vec(),
            400,
            "y_treshold",
        ),
        (
            "p_threshold above 1",
            "application/json",
            "risk",
            br#"{"index":"slip","x":[[5.0]],"y_threshold":0.5,"p_threshold":2}"#.to_vec(),
            400,
            "p_threshold",
        ),
    ];
    for (what, ctype, endpoint, body, want, says) in cases {
        let path = format!("/v1/missions/{id}/{endpoint}");
        let (status, content_type, v) = post_raw(&app, &path, ctype, body).await;
        assert_eq!(status, want, "{what}: {v}");
        assert_eq!(content_type, "application/problem+json", "{what}");
        assert_schema(&doc, "Problem", &v);
        let detail = v["detail"].as_str().unwrap();
        assert!(
            detail.contains(says),
            "{what}: {detail:?} should mention {says:?}"
        );
    }
    assert_eq!(
        count(&app, &samples).await,
        stored,
        "nothing of a refused batch is stored"
    );

    let too_many: Vec<Vec<f64>> = (0..10_001).map(|i| vec![i as f64 * 0.001]).collect();
    let (status, v) = app
        .post(
            &format!("/v1/missions/{id}/predict"),
            &json!({"index": "slip", "x": too_many}),
        )
        .await;
    assert_eq!(status, 413, "{v}");
    let (status, v) = app
        .get(&format!("/v1/missions/{id}/curve?index=slip&from=10&to=0"))
        .await;
    assert_eq!(status, 400, "{v}");
    let (status, v) = app.get(&format!("/v1/missions/{id}/curve?step=fast")).await;
    assert_eq!(status, 400, "{v}");

    // Unknown names.
    let (status, v) = app
        .post(
            "/v1/missions",
            &json!({"name": "x", "sources": ["atlantis"]}),
        )
        .await;
    // A source the library lacks is a missing resource, like a path's.
    assert_eq!(status, 404);
    assert!(v["detail"].as_str().unwrap().contains("atlantis"), "{v}");
    let (status, _) = app.get("/v1/domains/atlantis/models/slip").await;
    assert_eq!(status, 404);
    let (status, _) = app
        .post(
            "/v1/missions/m999999/samples",
            &json!({"samples": [{"pitch_deg": 1, "slip": 0.1}]}),
        )
        .await;
    assert_eq!(status, 404);
    let (status, v) = app.get("/v2/everything").await;
    assert_eq!(status, 404);
    assert!(v["detail"].as_str().unwrap().contains("openapi"), "{v}");
    assert_eq!(count(&app, "/v1/domains/gravel/samples").await, library);

    // The same over gRPC.
    let mut missions = MissionsClient::new(grpc_channel(&app).await);
    let point = |x: Vec<f64>| pb::Point { x };
    let e = missions
        .predict(pb::PredictRequest {
            mission_id: id.clone(),
            index: "slip".into(),
            x: vec![point(vec![1.0, 2.0])],
            y_threshold: None,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::InvalidArgument, "{e}");
    let e = missions
        .append_samples(pb::AppendSamplesRequest {
            batch_id: String::new(),
            mission_id: "m999999".into(),
            samples: vec![pb::Sample {
                pitch_deg: 1.0,
                slip: Some(0.1),
                ..Default::default()
            }],
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::NotFound, "{e}");
    let sample = |pitch: f64, slip: f64| pb::Sample {
        pitch_deg: pitch,
        slip: Some(slip),
        ..Default::default()
    };
    // A stream whose second message is bad: the first is stored, and the
    // error says so; nothing of the bad message is.
    let stream = vec![
        pb::AppendSamplesRequest {
            batch_id: String::new(),
            mission_id: id.clone(),
            samples: vec![sample(4.0, 0.1), sample(4.5, 0.12)],
        },
        pb::AppendSamplesRequest {
            batch_id: String::new(),
            mission_id: id.clone(),
            samples: vec![sample(5.0, 0.1), sample(f64::NAN, 0.1)],
        },
    ];
    let e = missions
        .stream_samples(tokio_stream::iter(stream))
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::InvalidArgument, "{e}");
    assert!(
        e.message()
            .contains("2 samples of earlier messages were stored"),
        "{e}"
    );
    assert_eq!(count(&app, &samples).await, stored + 2);
    app.stop().await;
}

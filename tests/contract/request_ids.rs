//! One request followed through the log: the id a client sends comes back
//! on the reply and names every log line the request caused.

use std::path::Path;
use std::time::Duration;

use serde_json::{Value, json};
use travd::api::grpc_proto::v1 as pb;
use travd::api::grpc_proto::v1::missions_client::MissionsClient;

use crate::server::Server;
use crate::{fresh_dir, grpc_channel, json_of};

const ID: &str = "abc123";

/// The JSON log lines written since `from` bytes into `log`.
fn lines_since(log: &Path, from: usize) -> Vec<Value> {
    let text = std::fs::read_to_string(log).unwrap();
    text[from..]
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

/// The request id of the outermost span a log line was written in.
fn request_id_of(line: &Value) -> Option<&str> {
    line["spans"]
        .as_array()?
        .iter()
        .find_map(|s| s["request_id"].as_str())
}

#[tokio::test]
async fn a_request_id_comes_back_and_names_every_log_line_the_request_caused() {
    travd::api::tls::install_default_provider();
    let dir = fresh_dir("ids");
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("travd.log");
    let mut server = Server::start_logging(
        &dir.join("store"),
        &["--log-format", "json"],
        "travd=debug",
        &log,
    );
    let http = reqwest::Client::new();
    server.wait_up(&http).await;
    // A domain without samples fits nothing in the background.
    let put = http
        .put(format!("{}/v1/domains/gravel", server.base))
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(put.status(), 200);
    let created: Value = json_of(
        http.post(format!("{}/v1/missions", server.base))
            .json(&json!({"name": "traced"})),
    )
    .await;
    let mission = created["id"].as_str().unwrap().to_string();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let from = std::fs::metadata(&log).unwrap().len() as usize;

    // REST: answered, refused (bad batch: nothing stored, no retraining),
    // and a model not yet there.
    let mut statuses = Vec::new();
    for (method, path, body) in [
        (
            reqwest::Method::GET,
            format!("/v1/missions/{mission}"),
            None,
        ),
        (
            reqwest::Method::POST,
            format!("/v1/missions/{mission}/samples"),
            Some(json!({"samples": [{"pitch_deg": "steep"}]})),
        ),
        (
            reqwest::Method::POST,
            format!("/v1/missions/{mission}/predict"),
            Some(json!({"index": "slip", "x": [[5.0]]})),
        ),
    ] {
        let mut request = http
            .request(method, format!("{}{path}", server.base))
            .header("x-request-id", ID);
        if let Some(body) = body {
            request = request.json(&body);
        }
        let reply = request.send().await.unwrap();
        assert_eq!(reply.headers()["x-request-id"], ID, "{path}");
        statuses.push(reply.status().as_u16());
    }
    assert_eq!(statuses[..2], [200, 400]);
    assert!(statuses[2] >= 400, "{statuses:?}");

    // gRPC: the id in the request metadata comes back in the reply's.
    let channel = grpc_channel(&server).await;
    let mut missions = MissionsClient::new(channel);
    let mut request = tonic::Request::new(pb::MissionRef {
        id: mission.clone(),
    });
    request
        .metadata_mut()
        .insert("x-request-id", ID.parse().unwrap());
    let reply = missions.get_mission(request).await.unwrap();
    assert_eq!(reply.metadata().get("x-request-id").unwrap(), ID);
    let mut request = tonic::Request::new(pb::MissionRef {
        id: "no such".into(),
    });
    request
        .metadata_mut()
        .insert("x-request-id", ID.parse().unwrap());
    let refused = missions.get_mission(request).await.unwrap_err();
    assert_eq!(refused.metadata().get("x-request-id").unwrap(), ID);

    tokio::time::sleep(Duration::from_millis(300)).await;
    let lines = lines_since(&log, from);
    eprintln!(
        "{} log lines from 5 requests, e.g. {}",
        lines.len(),
        lines[0]
    );
    assert!(
        lines.len() >= 5,
        "one line per request at least: {lines:#?}"
    );
    for line in &lines {
        assert_eq!(request_id_of(line), Some(ID), "{line}");
    }
    // The span says what the request was about.
    let about: Vec<&Value> = lines
        .iter()
        .filter(|l| l["spans"][0]["mission"] == mission.as_str())
        .collect();
    assert!(about.len() >= 4, "{lines:#?}");

    // Without an id the server makes one: 16 hex digits, one per request.
    let mut made = Vec::new();
    for _ in 0..2 {
        let reply = http
            .get(format!("{}/v1/missions", server.base))
            .send()
            .await
            .unwrap();
        made.push(
            reply.headers()["x-request-id"]
                .to_str()
                .unwrap()
                .to_string(),
        );
    }
    assert_ne!(made[0], made[1]);
    assert!(
        made.iter()
            .all(|m| m.len() == 16 && m.bytes().all(|b| b.is_ascii_hexdigit()))
    );
    server.terminate(Duration::from_secs(15));
}

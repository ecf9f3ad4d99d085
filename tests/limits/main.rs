//! Careless and hostile clients against the real binary: what
//! one client can make the server hold (metric series, connections, memory,
//! tasks, a shutdown) stays bounded, and retried or racing writes neither
//! double nor lose data.

use travd_test_support::server;

mod bodies;
mod connections;
mod idempotency;
mod races;
mod soak;
mod streams;

use serde_json::{Value, json};
use server::Server;
use travd_test_support::scratch::ScratchDir;

/// A scratch directory for one test's store, removed when dropped.
fn fresh_dir(tag: &str) -> ScratchDir {
    ScratchDir::new(&format!("limits-{tag}"))
}

/// A started, answering server on a fresh store.
async fn started(tag: &str, extra: &[&str]) -> (Server, reqwest::Client) {
    travd::api::tls::install_default_provider();
    let client = reqwest::Client::new();
    let mut server = Server::start_fresh(&format!("limits-{tag}"), extra);
    server.wait_up(&client).await;
    (server, client)
}

/// Sends one JSON request; the status and the JSON body (null if none).
async fn send(
    client: &reqwest::Client,
    method: reqwest::Method,
    url: String,
    body: Option<&Value>,
) -> (u16, Value) {
    let mut request = client.request(method, url);
    if let Some(body) = body {
        request = request.json(body);
    }
    let response = request.send().await.unwrap();
    let status = response.status().as_u16();
    let text = response.text().await.unwrap();
    (status, serde_json::from_str(&text).unwrap_or(Value::Null))
}

/// A source domain `name` (no samples) and a mission on the library's
/// default sources, so on it alone (named, a source without samples is
/// refused); the mission id.
async fn mission_on(server: &Server, client: &reqwest::Client, name: &str) -> String {
    let (status, _) = send(
        client,
        reqwest::Method::PUT,
        format!("{}/v1/domains/{name}", server.base),
        Some(&json!({})),
    )
    .await;
    assert!(status < 300, "{status}");
    let (status, mission) = send(
        client,
        reqwest::Method::POST,
        format!("{}/v1/missions", server.base),
        Some(&json!({"name": "m"})),
    )
    .await;
    assert_eq!(status, 201, "{mission}");
    mission["id"].as_str().unwrap().to_string()
}

/// A gRPC channel to `server`.
async fn grpc_channel(server: &Server) -> tonic::transport::Channel {
    tonic::transport::Endpoint::from_shared(server.grpc.clone())
        .unwrap()
        .connect()
        .await
        .unwrap()
}

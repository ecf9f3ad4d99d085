//! The API contract from outside (issue 16): what a client generated from
//! `/openapi.json` or the protos can rely on, against the real binary.

#[path = "../common/server.rs"]
mod server;

mod document;
#[cfg(feature = "otlp")]
mod otlp;
mod request_ids;
mod typed_model;

use std::path::PathBuf;

use serde_json::Value;

/// An empty directory for one test's files.
fn fresh_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("travd-contract-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Sends `request` and reads the JSON reply, whatever its status.
async fn json_of(request: reqwest::RequestBuilder) -> Value {
    request.send().await.unwrap().json().await.unwrap()
}

/// A gRPC channel to `server`.
async fn grpc_channel(server: &server::Server) -> tonic::transport::Channel {
    tonic::transport::Endpoint::from_shared(server.grpc.clone())
        .unwrap()
        .connect()
        .await
        .unwrap()
}

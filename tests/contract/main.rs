//! The API contract from outside: what a client generated from
//! `/openapi.json` or the protos can rely on, against the real binary.

use travd_test_support::server;

mod docs;
mod document;
mod intake;
#[cfg(feature = "otlp")]
mod otlp;
mod request_ids;
mod support;
mod tour;
mod typed_model;

use serde_json::Value;
use travd_test_support::scratch::ScratchDir;

/// A scratch directory for one test's files, removed when dropped.
fn fresh_dir(tag: &str) -> ScratchDir {
    ScratchDir::new(&format!("contract-{tag}"))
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

//! Request metrics for both transports and the Prometheus exposition.
//! Metrics go through the `metrics` facade; one process-wide Prometheus
//! recorder renders them at `/metrics`.

use std::sync::OnceLock;
use std::time::Instant;

use axum::extract::{MatchedPath, Request};
use axum::middleware::Next;
use axum::response::Response;
use metrics_exporter_prometheus::{PrometheusBuilder, PrometheusHandle};

static PROMETHEUS: OnceLock<Option<PrometheusHandle>> = OnceLock::new();

/// The process-wide Prometheus handle, installing the recorder on first
/// use; `None` if another recorder was installed first.
pub fn prometheus() -> Option<&'static PrometheusHandle> {
    PROMETHEUS
        .get_or_init(|| {
            let recorder = PrometheusBuilder::new().build_recorder();
            let handle = recorder.handle();
            metrics::set_global_recorder(recorder).ok().map(|_| handle)
        })
        .as_ref()
}

/// `GET /metrics` in the Prometheus text format.
pub async fn render() -> String {
    prometheus().map(|h| h.render()).unwrap_or_default()
}

/// Counts REST requests and their latency by route template and status.
pub async fn track_http(request: Request, next: Next) -> Response {
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "unmatched".to_string(), |p| p.as_str().to_string());
    let method = request.method().to_string();
    let started = Instant::now();
    let response = next.run(request).await;
    let status = response.status().as_u16().to_string();
    let labels = [("method", method), ("route", route), ("status", status)];
    metrics::counter!("travd_http_requests_total", &labels).increment(1);
    metrics::histogram!("travd_http_request_seconds", &labels)
        .record(started.elapsed().as_secs_f64());
    response
}

/// Counts gRPC calls and their latency (to the response headers) by method
/// and, where the reply carries it in its headers, grpc-status.
pub async fn track_grpc(request: Request, next: Next) -> Response {
    let method = request.uri().path().to_string();
    let started = Instant::now();
    let response = next.run(request).await;
    let code = response
        .headers()
        .get("grpc-status")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("0")
        .to_string();
    let labels = [("method", method), ("code", code)];
    metrics::counter!("travd_grpc_requests_total", &labels).increment(1);
    metrics::histogram!("travd_grpc_request_seconds", &labels)
        .record(started.elapsed().as_secs_f64());
    response
}

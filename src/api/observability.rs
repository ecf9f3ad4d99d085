//! Request metrics for both transports and the Prometheus exposition.
//! Metrics go through the `metrics` facade; one process-wide Prometheus
//! recorder renders them at `/metrics`.

use std::sync::OnceLock;
use std::time::Instant;

use axum::extract::{MatchedPath, Request};
use axum::http::Method;
use axum::middleware::Next;
use axum::response::Response;
use metrics_exporter_prometheus::{PrometheusBuilder, PrometheusHandle};

/// The one label value of every request that names no route or method
/// travd serves.
pub const UNMATCHED: &str = "unmatched";

/// Every gRPC method travd serves, by full path; a call to any other path
/// is counted as [`UNMATCHED`]. A test checks the list against the protos.
const GRPC_METHODS: [&str; 28] = [
    "/travd.v1.Domains/ListDomains",
    "/travd.v1.Domains/PutDomain",
    "/travd.v1.Domains/AppendDomainSamples",
    "/travd.v1.Domains/ListDomainSamples",
    "/travd.v1.Domains/GetReferenceModel",
    "/travd.v1.Domains/DeleteDomain",
    "/travd.v1.Domains/ReferenceCurve",
    "/travd.v1.Missions/CreateMission",
    "/travd.v1.Missions/ListMissions",
    "/travd.v1.Missions/GetMission",
    "/travd.v1.Missions/UpdateMission",
    "/travd.v1.Missions/DeleteMission",
    "/travd.v1.Missions/AppendSamples",
    "/travd.v1.Missions/StreamSamples",
    "/travd.v1.Missions/ListSamples",
    "/travd.v1.Missions/GetModel",
    "/travd.v1.Missions/WatchModel",
    "/travd.v1.Missions/Predict",
    "/travd.v1.Missions/Risk",
    "/travd.v1.Missions/Curve",
    "/travd.v1.Missions/EvaluateRoute",
    "/travd.v1.Missions/CompareRoutes",
    "/travd.v1.Missions/Promote",
    "/travd.v1.Missions/StreamTelemetry",
    "/grpc.health.v1.Health/Check",
    "/grpc.health.v1.Health/Watch",
    "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
    "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
];

/// UNIMPLEMENTED: what tonic answers for a method its service lacks.
const GRPC_UNIMPLEMENTED: &str = "12";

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
    // Tasks alive in the runtime: a leak (a stream's task outliving its
    // client) shows as a count that only grows.
    let tasks = tokio::runtime::Handle::current()
        .metrics()
        .num_alive_tasks();
    metrics::gauge!("travd_runtime_alive_tasks").set(tasks as f64);
    if let Some(bytes) = crate::memory::heap_in_use_bytes() {
        metrics::gauge!("travd_heap_in_use_bytes").set(bytes as f64);
    }
    prometheus().map(|h| h.render()).unwrap_or_default()
}

/// Counts REST requests and their latency by route template and status.
pub async fn track_http(request: Request, next: Next) -> Response {
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "unmatched".to_string(), |p| p.as_str().to_string());
    // Label values come only from a closed set: a made-up method or path
    // must not become a new series kept forever.
    let method = match *request.method() {
        Method::GET => "GET",
        Method::POST => "POST",
        Method::PUT => "PUT",
        Method::DELETE => "DELETE",
        Method::HEAD => "HEAD",
        Method::OPTIONS => "OPTIONS",
        Method::PATCH => "PATCH",
        _ => UNMATCHED,
    };
    let route = if method == UNMATCHED {
        UNMATCHED.to_string()
    } else {
        route
    };
    let started = Instant::now();
    let response = next.run(request).await;
    let status = response.status().as_u16().to_string();
    let labels = [
        ("method", method.to_string()),
        ("route", route),
        ("status", status),
    ];
    metrics::counter!("travd_http_requests_total", &labels).increment(1);
    metrics::histogram!("travd_http_request_seconds", &labels)
        .record(started.elapsed().as_secs_f64());
    response
}

/// Counts gRPC calls and their latency (to the response headers) by method
/// and, where the reply carries it in its headers, grpc-status.
pub async fn track_grpc(request: Request, next: Next) -> Response {
    let path = request.uri().path().to_string();
    let started = Instant::now();
    let response = next.run(request).await;
    let code = response
        .headers()
        .get("grpc-status")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("0")
        .to_string();
    let known = GRPC_METHODS.contains(&path.as_str()) && code != GRPC_UNIMPLEMENTED;
    let method = if known { path } else { UNMATCHED.to_string() };
    let code = match code.parse::<u8>() {
        Ok(c) if c <= 16 => code,
        _ => UNMATCHED.to_string(),
    };
    let labels = [("method", method), ("code", code)];
    metrics::counter!("travd_grpc_requests_total", &labels).increment(1);
    metrics::histogram!("travd_grpc_request_seconds", &labels)
        .record(started.elapsed().as_secs_f64());
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_known_grpc_methods_are_the_protos_rpcs() {
        let protos = [
            (
                "travd.v1.Domains",
                include_str!("../../proto/travd/v1/domains.proto"),
            ),
            (
                "travd.v1.Missions",
                include_str!("../../proto/travd/v1/missions.proto"),
            ),
        ];
        let mut from_protos: Vec<String> = Vec::new();
        for (service, text) in protos {
            for line in text.lines() {
                if let Some(rest) = line.trim().strip_prefix("rpc ") {
                    let name: String = rest.chars().take_while(|c| c.is_alphanumeric()).collect();
                    from_protos.push(format!("/{service}/{name}"));
                }
            }
        }
        let ours: Vec<String> = GRPC_METHODS
            .iter()
            .filter(|m| m.starts_with("/travd."))
            .map(|m| m.to_string())
            .collect();
        assert_eq!(ours, from_protos);
    }
}

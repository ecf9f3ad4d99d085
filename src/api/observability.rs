//! Request metrics for both transports and the Prometheus exposition.
//! Metrics go through the `metrics` facade; one process-wide Prometheus
//! recorder renders them at `/metrics`.

use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::OnceLock;
use std::time::Instant;

use axum::extract::{MatchedPath, Request};
use axum::http::Method;
use axum::middleware::Next;
use axum::response::Response;
use metrics::{Counter, Histogram};
use metrics_exporter_prometheus::{PrometheusBuilder, PrometheusHandle};

/// The one label value of every request that names no route or method
/// travd serves.
pub const UNMATCHED: &str = "unmatched";

/// Every gRPC method travd serves, by full path; a call to any other path
/// is counted as [`UNMATCHED`]. A test checks the list against the protos.
const GRPC_METHODS: [&str; 35] = [
    "/travd.v1.Domains/ListDomains",
    "/travd.v1.Domains/PutDomain",
    "/travd.v1.Domains/AppendDomainSamples",
    "/travd.v1.Domains/ListDomainSamples",
    "/travd.v1.Domains/GetReferenceModel",
    "/travd.v1.Domains/DeleteDomain",
    "/travd.v1.Domains/ReferenceCurve",
    "/travd.v1.Domains/ListMaps",
    "/travd.v1.Domains/PutMap",
    "/travd.v1.Domains/GetMap",
    "/travd.v1.Domains/DeleteMap",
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
    "/travd.v1.Missions/Plan",
    "/travd.v1.Missions/GetMapLayer",
    "/travd.v1.Missions/SuggestSamples",
    "/travd.v1.Missions/Promote",
    "/travd.v1.Missions/StreamTelemetry",
    "/grpc.health.v1.Health/Check",
    "/grpc.health.v1.Health/Watch",
    "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
    "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
];

/// UNIMPLEMENTED: what tonic answers for a method its service lacks.
const GRPC_UNIMPLEMENTED: u16 = 12;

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
/// A request series' two handles: its count and its latency.
type Series = (Counter, Histogram);

/// One route's (or gRPC method's) series, by HTTP method and status.
type RouteSeries = HashMap<(&'static str, u16), Series>;

thread_local! {
    /// Each worker thread's handles by route (or gRPC method), then by
    /// HTTP method (empty for gRPC) and status: a request looks its series
    /// up without allocating its labels or taking the registry's lock. The
    /// label values are a closed set (routes, methods, statuses), so the
    /// map stays bounded.
    static SERIES: RefCell<HashMap<String, RouteSeries>> =
        RefCell::new(HashMap::new());
}

/// The handles of one series, registered on a thread's first request of it.
fn series(route: &str, key: (&'static str, u16), register: impl FnOnce() -> Series) -> Series {
    SERIES.with(|cache| {
        let mut cache = cache.borrow_mut();
        if let Some(found) = cache.get(route).and_then(|by_key| by_key.get(&key)) {
            return found.clone();
        }
        let made = register();
        cache
            .entry(route.to_string())
            .or_default()
            .insert(key, made.clone());
        made
    })
}

pub async fn track_http(request: Request, next: Next) -> Response {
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
    // A clone shares the matched path's text.
    let matched = request
        .extensions()
        .get::<MatchedPath>()
        .filter(|_| method != UNMATCHED)
        .cloned();
    let started = Instant::now();
    let response = next.run(request).await;
    let status = response.status().as_u16();
    let route = matched.as_ref().map_or(UNMATCHED, MatchedPath::as_str);
    let (count, seconds) = series(route, (method, status), || {
        let labels = [
            ("method", method.to_string()),
            ("route", route.to_string()),
            ("status", status.to_string()),
        ];
        (
            metrics::counter!("travd_http_requests_total", &labels),
            metrics::histogram!("travd_http_request_seconds", &labels),
        )
    });
    count.increment(1);
    seconds.record(started.elapsed().as_secs_f64());
    response
}

pub async fn track_grpc(request: Request, next: Next) -> Response {
    let path = GRPC_METHODS
        .iter()
        .find(|m| **m == request.uri().path())
        .copied();
    let started = Instant::now();
    let response = next.run(request).await;
    // 17 for a status that is not one of gRPC's codes 0-16.
    let code = match response.headers().get("grpc-status") {
        None => 0,
        Some(v) => v
            .to_str()
            .ok()
            .and_then(|c| c.parse::<u16>().ok())
            .filter(|c| *c <= 16)
            .unwrap_or(17),
    };
    let method = match path {
        Some(p) if code != GRPC_UNIMPLEMENTED => p,
        _ => UNMATCHED,
    };
    let (count, seconds) = series(method, ("", code), || {
        let code = if code <= 16 {
            code.to_string()
        } else {
            UNMATCHED.to_string()
        };
        let labels = [("method", method.to_string()), ("code", code)];
        (
            metrics::counter!("travd_grpc_requests_total", &labels),
            metrics::histogram!("travd_grpc_request_seconds", &labels),
        )
    });
    count.increment(1);
    seconds.record(started.elapsed().as_secs_f64());
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `router` answers `method` `path` (its body dropped).
    async fn send(router: &mut axum::Router, method: &str, path: &str) {
        use tower_service::Service;
        let request = Request::builder()
            .method(method)
            .uri(path)
            .body(axum::body::Body::empty())
            .expect("a request");
        router.call(request).await.expect("an answer");
    }

    /// The value of the exposition's line that starts with `series`.
    fn count(rendered: &str, series: &str) -> Option<f64> {
        rendered
            .lines()
            .find_map(|l| l.strip_prefix(series))
            .and_then(|rest| rest.trim().parse().ok())
    }

    /// Each request lands in its series by route, method and status (gRPC:
    /// by method and code), a made-up method or path in `unmatched`, and
    /// the cached handles count every request.
    #[tokio::test]
    async fn requests_are_counted_by_their_closed_set_of_labels() {
        let handle = prometheus().expect("the process's recorder");
        let mut http = axum::Router::new()
            .route("/probe/{id}", axum::routing::get(|| async { "ok" }))
            .layer(axum::middleware::from_fn(track_http));
        for path in ["/probe/a", "/probe/b", "/probe/c"] {
            send(&mut http, "GET", path).await;
        }
        send(&mut http, "BREW", "/probe/a").await;
        let mut grpc = axum::Router::new()
            .route(
                "/travd.v1.Missions/Predict",
                axum::routing::post(|| async { ([("grpc-status", "5")], "") }),
            )
            .fallback(|| async { ([("grpc-status", "12")], "") })
            .layer(axum::middleware::from_fn(track_grpc));
        for _ in 0..2 {
            send(&mut grpc, "POST", "/travd.v1.Missions/Predict").await;
        }
        send(&mut grpc, "POST", "/made.Up/Method").await;
        let rendered = handle.render();
        let http = "travd_http_requests_total{method=\"GET\",route=\"/probe/{id}\",status=\"200\"}";
        assert_eq!(count(&rendered, http), Some(3.0), "{rendered}");
        let brewed =
            "travd_http_requests_total{method=\"unmatched\",route=\"unmatched\",status=\"405\"}";
        assert_eq!(count(&rendered, brewed), Some(1.0), "{rendered}");
        let predict = "travd_grpc_requests_total{method=\"/travd.v1.Missions/Predict\",code=\"5\"}";
        assert_eq!(count(&rendered, predict), Some(2.0), "{rendered}");
        let unknown = "travd_grpc_requests_total{method=\"unmatched\",code=\"12\"}";
        assert_eq!(count(&rendered, unknown), Some(1.0), "{rendered}");
    }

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

//! Request ids: each REST request and gRPC call runs inside a tracing span
//! carrying its `x-request-id` (the client's, or one made here), so every
//! log line it causes names it; the id goes back on the response (gRPC: the
//! reply's initial metadata) for the client to quote.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use axum::extract::{MatchedPath, Request};
use axum::http::HeaderValue;
use axum::middleware::Next;
use axum::response::Response;
use tracing::Instrument;

/// The header both transports read and answer.
pub const HEADER: &str = "x-request-id";

/// Longest id taken from a client; a longer or unprintable one is replaced.
pub const MAX_LEN: usize = 128;

/// A request's id: 1 to [`MAX_LEN`] visible ASCII characters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RequestId(String);

impl RequestId {
    /// The client's id if it is usable, else a new one.
    pub fn of(headers: &axum::http::HeaderMap) -> Self {
        headers
            .get(HEADER)
            .and_then(|v| v.to_str().ok())
            .and_then(Self::parse)
            .unwrap_or_else(Self::generate)
    }

    /// A client's id, if it is 1 to [`MAX_LEN`] visible ASCII characters.
    pub fn parse(s: &str) -> Option<Self> {
        let usable = !s.is_empty() && s.len() <= MAX_LEN && s.bytes().all(|b| b.is_ascii_graphic());
        usable.then(|| Self(s.to_string()))
    }

    /// A new id: 16 hex digits, distinct within the process and, by its
    /// seed from the start time and process id, across restarts.
    pub fn generate() -> Self {
        static SEED: OnceLock<u64> = OnceLock::new();
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let seed = *SEED.get_or_init(|| {
            let nanos = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64);
            nanos ^ (u64::from(std::process::id()) << 32)
        });
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        Self(format!("{:016x}", splitmix64(seed.wrapping_add(n))))
    }

    /// The id as sent on the wire.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

/// SplitMix64's output step: a bijection, so distinct counters give
/// distinct ids, scattered so that ids do not look sequential.
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The mission or domain a REST path names, for the span.
fn subject(path: &str) -> (Option<&str>, Option<&str>) {
    let mut parts = path.trim_start_matches('/').split('/');
    match (parts.next(), parts.next(), parts.next()) {
        (Some("v1"), Some("missions"), Some(id)) if !id.is_empty() => (Some(id), None),
        (Some("v1"), Some("domains"), Some(name)) if !name.is_empty() => (None, Some(name)),
        _ => (None, None),
    }
}

/// REST: runs the request in its span and logs its outcome there
/// (warn for 5xx, info for 4xx, debug otherwise: a busy service's successes
/// are counted in `/metrics`, not written line by line).
pub async fn trace_http(request: Request, next: Next) -> Response {
    let id = RequestId::of(request.headers());
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map_or(crate::api::observability::UNMATCHED, |p| p.as_str())
        .to_string();
    let (mission, domain) = subject(request.uri().path());
    let span = tracing::info_span!(
        "request",
        request_id = id.as_str(),
        transport = "http",
        method = %request.method(),
        route = %route,
        mission = mission,
        domain = domain,
        status = tracing::field::Empty,
        ms = tracing::field::Empty,
    );
    let response = run_in(span.clone(), request, next).await;
    let status = response.status().as_u16();
    span.record("status", status);
    span.in_scope(|| match status {
        500.. => tracing::warn!(status, "request failed"),
        400.. => tracing::info!(status, "request refused"),
        _ => tracing::debug!(status, "request done"),
    });
    answer_with(id, response)
}

/// gRPC: the same, with the method's path as the route and the gRPC status
/// code (from the reply's headers when the call ended there) as the status.
pub async fn trace_grpc(request: Request, next: Next) -> Response {
    let id = RequestId::of(request.headers());
    let span = tracing::info_span!(
        "request",
        request_id = id.as_str(),
        transport = "grpc",
        route = %request.uri().path(),
        mission = tracing::field::Empty,
        domain = tracing::field::Empty,
        status = tracing::field::Empty,
        ms = tracing::field::Empty,
    );
    let response = run_in(span.clone(), request, next).await;
    // A streaming reply ends later, with trailers; its headers say 0.
    let status: u16 = response
        .headers()
        .get("grpc-status")
        .and_then(|v| v.to_str().ok()?.parse().ok())
        .unwrap_or(0);
    span.record("status", status);
    span.in_scope(|| match status {
        // DEADLINE_EXCEEDED, INTERNAL, UNAVAILABLE: the server's side.
        4 | 13 | 14 => tracing::warn!(status, "call failed"),
        1.. => tracing::info!(status, "call refused"),
        0 => tracing::debug!(status, "call answered"),
    });
    answer_with(id, response)
}

/// Runs the rest of the stack inside `span`, recording the time taken.
async fn run_in(span: tracing::Span, request: Request, next: Next) -> Response {
    let started = Instant::now();
    let response = next.run(request).instrument(span.clone()).await;
    span.record("ms", started.elapsed().as_secs_f64() * 1e3);
    response
}

/// The response with the request's id on it.
fn answer_with(id: RequestId, mut response: Response) -> Response {
    if let Ok(value) = HeaderValue::from_str(id.as_str()) {
        response.headers_mut().insert(HEADER, value);
    }
    response
}

/// Names the mission a call is about on the current request's span (gRPC
/// carries it in the message, not the path).
pub fn record_mission(id: &str) {
    tracing::Span::current().record("mission", id);
}

/// Names the domain a call is about on the current request's span.
pub fn record_domain(name: &str) {
    tracing::Span::current().record("domain", name);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_usable_client_id_is_kept_and_anything_else_replaced() {
        let mut headers = axum::http::HeaderMap::new();
        headers.insert(HEADER, HeaderValue::from_static("abc123"));
        assert_eq!(RequestId::of(&headers).as_str(), "abc123");
        for bad in ["", "two words", &"x".repeat(MAX_LEN + 1)] {
            assert!(RequestId::parse(bad).is_none(), "{bad:?}");
        }
        assert!(RequestId::parse(&"x".repeat(MAX_LEN)).is_some());
        headers.insert(HEADER, HeaderValue::from_static("two words"));
        let made = RequestId::of(&headers);
        assert_eq!(made.as_str().len(), 16);
        assert!(made.as_str().bytes().all(|b| b.is_ascii_hexdigit()));
    }

    #[test]
    fn generated_ids_are_distinct() {
        let ids: std::collections::HashSet<String> = (0..10_000)
            .map(|_| RequestId::generate().as_str().to_string())
            .collect();
        assert_eq!(ids.len(), 10_000);
    }

    #[test]
    fn the_subject_of_a_path_is_its_mission_or_domain() {
        assert_eq!(subject("/v1/missions/m3/predict"), (Some("m3"), None));
        assert_eq!(subject("/v1/domains/gravel"), (None, Some("gravel")));
        assert_eq!(subject("/v1/missions"), (None, None));
        assert_eq!(subject("/"), (None, None));
    }
}

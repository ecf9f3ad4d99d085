//! Bounded work per request: at most `max_queued` requests in flight
//! (waiting for or running on the blocking pool), past it an immediate
//! 503 with `Retry-After` (gRPC UNAVAILABLE) instead of an unbounded queue;
//! and each admitted request limited to the call timeout.

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::limits::Limits;
use super::rest::error::problem;

/// Seconds a shed client is told to wait before retrying.
pub const RETRY_AFTER_S: u64 = 1;

/// gRPC methods that may run as long as their client streams: neither
/// counted as queued work nor cut by the call timeout (their messages
/// have the stream-idle timeout instead).
pub const LONG_GRPC_CALLS: [&str; 4] = [
    "/travd.v1.Missions/StreamSamples",
    "/travd.v1.Missions/StreamTelemetry",
    "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
    "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
];

/// The admission state shared by both transports.
#[derive(Debug)]
pub struct Load {
    slots: Arc<Semaphore>,
    limits: Limits,
}

impl Load {
    /// Admission under `limits` (`max_queued` slots, `call_timeout`).
    pub fn new(limits: Limits) -> Arc<Self> {
        Arc::new(Self {
            slots: Arc::new(Semaphore::new(limits.max_queued)),
            limits,
        })
    }

    /// The limits it admits under.
    pub fn limits(&self) -> Limits {
        self.limits
    }

    /// A slot, or `None` (counted) when every slot is taken.
    fn admit(&self, transport: &'static str) -> Option<OwnedSemaphorePermit> {
        let slot = self.slots.clone().try_acquire_owned().ok();
        if slot.is_none() {
            metrics::counter!("travd_shed_requests_total", "transport" => transport).increment(1);
        }
        slot
    }
}

/// REST: admits, limits to the call timeout, or sheds with 503.
pub async fn admit_rest(State(load): State<Arc<Load>>, request: Request, next: Next) -> Response {
    let Some(_slot) = load.admit("rest") else {
        let mut response = problem(
            StatusCode::SERVICE_UNAVAILABLE,
            "overloaded",
            &format!(
                "{} requests are in flight, the most this server takes: retry after {RETRY_AFTER_S} s",
                load.limits.max_queued
            ),
        );
        response
            .headers_mut()
            .insert(header::RETRY_AFTER, HeaderValue::from(RETRY_AFTER_S));
        return response;
    };
    let timeout = load.limits.call_timeout;
    match tokio::time::timeout(timeout, next.run(request)).await {
        Ok(response) => response,
        // Its work on the blocking pool runs to its end, so nothing is
        // left half done; the client retries with its Idempotency-Key.
        Err(_) => problem(
            StatusCode::SERVICE_UNAVAILABLE,
            "unavailable",
            &format!("the request took longer than {} s", timeout.as_secs_f64()),
        ),
    }
}

/// gRPC: the same for every call but [`LONG_GRPC_CALLS`]; sheds with
/// UNAVAILABLE, times out with DEADLINE_EXCEEDED.
pub async fn admit_grpc(State(load): State<Arc<Load>>, request: Request, next: Next) -> Response {
    if LONG_GRPC_CALLS.contains(&request.uri().path()) {
        return next.run(request).await;
    }
    let Some(_slot) = load.admit("grpc") else {
        return tonic::Status::unavailable(format!(
            "{} calls are in flight, the most this server takes: retry after {RETRY_AFTER_S} s",
            load.limits.max_queued
        ))
        .into_http::<axum::body::Body>()
        .into_response();
    };
    let timeout = load.limits.call_timeout;
    match tokio::time::timeout(timeout, next.run(request)).await {
        Ok(response) => response,
        Err(_) => tonic::Status::deadline_exceeded(format!(
            "the call took longer than {} s",
            timeout.as_secs_f64()
        ))
        .into_http::<axum::body::Body>()
        .into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// A router whose one route waits for a permit of `release`.
    fn held(load: Arc<Load>, release: Arc<Semaphore>) -> axum::Router {
        axum::Router::new()
            .route(
                "/",
                axum::routing::get(move || {
                    let release = release.clone();
                    async move {
                        release.acquire().await.unwrap().forget();
                        "done"
                    }
                }),
            )
            .layer(axum::middleware::from_fn_with_state(load, admit_rest))
    }

    async fn call(router: axum::Router) -> Response {
        use tower_service::Service;
        let request = Request::builder()
            .uri("/")
            .body(axum::body::Body::empty())
            .unwrap();
        router.clone().call(request).await.unwrap()
    }

    #[tokio::test]
    async fn past_the_queue_a_request_is_shed_with_retry_after_and_a_slot_frees_on_completion() {
        let limits = Limits {
            max_queued: 2,
            ..Limits::default()
        };
        let load = Load::new(limits);
        let release = Arc::new(Semaphore::new(0));
        let router = held(load.clone(), release.clone());
        let first = tokio::spawn(call(router.clone()));
        let second = tokio::spawn(call(router.clone()));
        while load.slots.available_permits() > 0 {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let shed = call(router.clone()).await;
        assert_eq!(shed.status(), StatusCode::SERVICE_UNAVAILABLE);
        assert_eq!(shed.headers()[header::RETRY_AFTER], "1");
        release.add_permits(2);
        assert_eq!(first.await.unwrap().status(), StatusCode::OK);
        assert_eq!(second.await.unwrap().status(), StatusCode::OK);
        assert_eq!(load.slots.available_permits(), 2, "both slots returned");
        let again = tokio::spawn(call(router.clone()));
        while load.slots.available_permits() == 2 {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        release.add_permits(1);
        assert_eq!(again.await.unwrap().status(), StatusCode::OK);
    }

    #[tokio::test]
    async fn a_request_past_the_call_timeout_is_answered_503() {
        let limits = Limits {
            call_timeout: Duration::from_millis(50),
            ..Limits::default()
        };
        let load = Load::new(limits);
        let router = held(load.clone(), Arc::new(Semaphore::new(0)));
        let response = call(router).await;
        assert_eq!(response.status(), StatusCode::SERVICE_UNAVAILABLE);
        assert_eq!(load.slots.available_permits(), limits.max_queued);
    }
}

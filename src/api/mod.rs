//! Transports: thin translations between the wire and [`crate::service`].

pub mod auth;
pub mod grpc;
pub mod grpc_proto;
pub mod guard;
pub mod limits;
pub mod listen;
pub mod load;
pub mod observability;
pub mod parse;
pub mod request_id;
pub mod rest;
pub mod tls;

use std::sync::Arc;

use crate::service::{PredictQuery, Prediction, Service, ServiceError};

/// Most points of a query answered where it arrives, on the async runtime,
/// when its mission is held in memory: a one-point query's model work is
/// tens of microseconds, less than a hand-off to the blocking pool and back.
const INLINE_QUERY_POINTS: usize = 4;

/// Runs a service call on the blocking pool: fits and solves must not stall
/// the async runtime. Shared by both transports. The call stays in the
/// request's span, so its log lines carry the request id.
pub async fn blocking<T: Send + 'static>(
    service: &Arc<Service>,
    f: impl FnOnce(&Service) -> Result<T, ServiceError> + Send + 'static,
) -> Result<T, ServiceError> {
    let service = service.clone();
    let span = tracing::Span::current();
    tokio::task::spawn_blocking(move || span.in_scope(|| f(&service)))
        .await
        .map_err(|e| ServiceError::Internal(e.to_string()))?
}

/// A predict for either transport: a small query of a mission held in
/// memory runs here, anything else on the blocking pool.
pub async fn predict(
    service: &Arc<Service>,
    id: crate::domain::MissionId,
    x: Vec<Vec<f64>>,
    query: PredictQuery,
) -> Result<Prediction, ServiceError> {
    let held = (x.len() <= INLINE_QUERY_POINTS)
        .then(|| service.predict_held(&id, &x, query))
        .flatten();
    match held {
        Some(answer) => answer,
        None => blocking(service, move |s| s.predict(&id, &x, query)).await,
    }
}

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

use crate::service::{Service, ServiceError};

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

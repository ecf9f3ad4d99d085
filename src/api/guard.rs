//! The access-control checks at each transport's door (rules in
//! [`crate::api::auth`]): a REST middleware, a gRPC middleware that leaves
//! the principal for handlers, and the handlers' ingest check.

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::auth::{Auth, AuthError, Need, Principal, grpc_need, rest_need};
use crate::service::ServiceError;

impl From<AuthError> for ServiceError {
    fn from(e: AuthError) -> Self {
        match e {
            AuthError::Forbidden { .. } => Self::Forbidden(e.to_string()),
            _ => Self::Unauthenticated(e.to_string()),
        }
    }
}

/// REST: every request authenticated and checked against its need.
pub async fn rest_guard(State(auth): State<Arc<Auth>>, request: Request, next: Next) -> Response {
    let header = request
        .headers()
        .get(axum::http::header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok());
    let need = rest_need(request.method(), request.uri().path());
    match auth.authenticate(header).and_then(|p| p.require(&need)) {
        Ok(()) => next.run(request).await,
        Err(e) => crate::api::rest::error::ApiError(e.into()).into_response(),
    }
}

/// gRPC: health and reflection stay open; every other call is
/// authenticated, checked against its method's need, and carries its
/// principal to the handler (which checks ingest against the message).
pub async fn grpc_guard(
    State(auth): State<Arc<Auth>>,
    mut request: Request,
    next: Next,
) -> Response {
    let path = request.uri().path().to_string();
    if path.starts_with("/grpc.health.") || path.starts_with("/grpc.reflection.") {
        return next.run(request).await;
    }
    let header = request
        .headers()
        .get(axum::http::header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok());
    let principal = auth
        .authenticate(header)
        .and_then(|p| match grpc_need(&path) {
            Some(need) => p.require(&need).map(|_| p),
            None => Ok(p),
        });
    match principal {
        Ok(p) => {
            request.extensions_mut().insert(p);
            next.run(request).await
        }
        Err(e) => tonic::Status::from(ServiceError::from(e)).into_http(),
    }
}

/// The principal the gRPC guard attached, for handlers' own checks.
pub fn principal_of<T>(request: &tonic::Request<T>) -> Principal {
    request
        .extensions()
        .get::<Principal>()
        .cloned()
        .unwrap_or_else(Principal::nobody)
}

/// A gRPC handler's check that its caller may add samples to `mission`.
pub fn require_ingest<T>(request: &tonic::Request<T>, mission: &str) -> Result<(), tonic::Status> {
    principal_of(request)
        .require(&Need::Ingest(mission.to_string()))
        .map_err(|e| tonic::Status::from(ServiceError::from(e)))
}

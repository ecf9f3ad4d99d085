//! The REST API (axum): routes, request bodies and the blocking bridge.

mod body;
mod domains;
pub mod error;
mod missions;
pub mod openapi;

use std::sync::Arc;

use axum::Router;
use axum::routing::get;

use crate::service::{Service, ServiceError};
use error::ApiError;

/// Largest request body accepted (bytes).
pub const MAX_BODY: usize = 16 * 1024 * 1024;

/// [`crate::api::blocking`] with the error mapped for REST.
async fn blocking<T: Send + 'static>(
    service: &Arc<Service>,
    f: impl FnOnce(&Service) -> Result<T, ServiceError> + Send + 'static,
) -> Result<T, ApiError> {
    super::blocking(service, f).await.map_err(ApiError)
}

/// The REST router.
pub fn router(service: Arc<Service>) -> Router {
    Router::new()
        .route("/healthz", get(|| async { "ok" }))
        .route("/readyz", get(|| async { "ready" }))
        .route("/metrics", get(crate::api::telemetry::render))
        .route("/openapi.json", get(openapi::document))
        .merge(domains::routes())
        .merge(missions::routes())
        .fallback(|| async {
            ApiError(ServiceError::NotFound(
                "no such path; see /openapi.json for the API".into(),
            ))
        })
        .layer(axum::middleware::from_fn(crate::api::telemetry::track_http))
        .layer(axum::extract::DefaultBodyLimit::max(MAX_BODY))
        .with_state(service)
}

//! The REST API (axum): routes, request bodies and the blocking bridge.

mod domains;
pub mod error;
mod missions;

use std::sync::Arc;

use axum::Router;
use axum::body::Bytes;
use axum::http::HeaderMap;
use axum::routing::get;
use serde::Deserialize;

use crate::samples::Sample;
use crate::samples::csv::parse_samples;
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

#[derive(Deserialize)]
struct SampleBatch {
    samples: Vec<Sample>,
}

/// Samples from a JSON `{"samples": [...]}` or a `text/csv` body.
fn parse_batch(headers: &HeaderMap, body: &Bytes) -> Result<Vec<Sample>, ApiError> {
    let is_csv = headers
        .get(axum::http::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("text/csv"));
    if is_csv {
        let text = std::str::from_utf8(body)
            .map_err(|e| ApiError(ServiceError::Invalid(format!("CSV is not UTF-8: {e}"))))?;
        Ok(parse_samples(text)?)
    } else {
        let batch: SampleBatch = serde_json::from_slice(body).map_err(|e| {
            ApiError(ServiceError::Invalid(format!(
                "body is not {{\"samples\": [...]}}: {e}"
            )))
        })?;
        Ok(batch.samples)
    }
}

impl From<crate::samples::SampleError> for ApiError {
    fn from(e: crate::samples::SampleError) -> Self {
        Self(ServiceError::Samples(e))
    }
}

/// The REST router.
pub fn router(service: Arc<Service>) -> Router {
    Router::new()
        .route("/healthz", get(|| async { "ok" }))
        .route("/readyz", get(|| async { "ready" }))
        .merge(domains::routes())
        .merge(missions::routes())
        .layer(axum::extract::DefaultBodyLimit::max(MAX_BODY))
        .with_state(service)
}

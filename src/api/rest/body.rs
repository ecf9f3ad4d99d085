//! Request bodies whose every failure is a problem+json answer: axum's own
//! rejections are plain text, which a client cannot parse as an error.

use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::{HeaderMap, StatusCode, header};
use serde::Deserialize;
use serde::de::DeserializeOwned;

use super::error::ApiError;
use crate::samples::Sample;
use crate::samples::csv::parse_samples;
use crate::service::ServiceError;

/// The raw body, or a 413 over the size limit.
pub struct RawBody(pub Bytes);

impl<S: Send + Sync> FromRequest<S> for RawBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        Bytes::from_request(req, state)
            .await
            .map(Self)
            .map_err(|e| {
                ApiError(if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                    ServiceError::TooLarge(format!(
                        "the body is over {} bytes: send smaller batches",
                        super::MAX_BODY
                    ))
                } else {
                    ServiceError::Invalid(format!("could not read the body: {e}"))
                })
            })
    }
}

/// A JSON body of `T`; a body that does not decode says where and why.
pub struct ApiJson<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let RawBody(bytes) = RawBody::from_request(req, state).await?;
        serde_json::from_slice(&bytes).map(Self).map_err(|e| {
            ApiError(ServiceError::Invalid(format!(
                "the JSON body does not decode: {e}"
            )))
        })
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SampleBatch {
    samples: Vec<Sample>,
}

/// Samples from a JSON `{"samples": [...]}` or a `text/csv` body.
pub fn parse_batch(headers: &HeaderMap, body: &Bytes) -> Result<Vec<Sample>, ApiError> {
    let is_csv = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("text/csv"));
    if is_csv {
        let text = std::str::from_utf8(body)
            .map_err(|e| ApiError(ServiceError::Invalid(format!("CSV is not UTF-8: {e}"))))?;
        parse_samples(text).map_err(|e| ApiError(ServiceError::Samples(e)))
    } else {
        let batch: SampleBatch = serde_json::from_slice(body).map_err(|e| {
            ApiError(ServiceError::Invalid(format!(
                "body is not {{\"samples\": [...]}} (or send text/csv): {e}"
            )))
        })?;
        Ok(batch.samples)
    }
}

//! Request bodies whose every failure is a problem+json answer: axum's own
//! rejections are plain text, which a client cannot parse as an error.

use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::{HeaderMap, header};
use serde::Deserialize;
use serde::de::DeserializeOwned;

use super::bounded::{Bounded, decode_json};
use super::error::ApiError;
use crate::domain::MAX_BATCH;
use crate::domain::{BatchKey, FieldError};
use crate::samples::Sample;
use crate::samples::csv::parse_samples_at_most;
use crate::service::{Ingested, ServiceError};

/// The raw body, or a 413 over the size limit.
pub struct RawBody(pub Bytes);

impl<S: Send + Sync> FromRequest<S> for RawBody {
    type Rejection = ApiError;

    /// Reads the body into one buffer sized from `content-length` (never
    /// past [`super::MAX_BODY`]), so a large body is held once, not once
    /// in chunks and again joined.
    async fn from_request(req: Request, _: &S) -> Result<Self, Self::Rejection> {
        let too_large = || {
            ApiError(ServiceError::TooLarge(format!(
                "the body is over {} bytes: send smaller batches",
                super::MAX_BODY
            )))
        };
        let declared = req
            .headers()
            .get(header::CONTENT_LENGTH)
            .and_then(|v| v.to_str().ok()?.parse::<usize>().ok());
        if declared.is_some_and(|n| n > super::MAX_BODY) {
            return Err(too_large());
        }
        let mut buffer = Vec::with_capacity(declared.unwrap_or(0));
        let mut frames = req.into_body().into_data_stream();
        while let Some(frame) = tokio_stream::StreamExt::next(&mut frames).await {
            let chunk = frame.map_err(|e| {
                ApiError(ServiceError::Invalid(format!(
                    "could not read the body: {e}"
                )))
            })?;
            if buffer.len() + chunk.len() > super::MAX_BODY {
                return Err(too_large());
            }
            buffer.extend_from_slice(&chunk);
        }
        Ok(Self(Bytes::from(buffer)))
    }
}

/// A JSON body of `T`; a body that does not decode says where and why.
pub struct ApiJson<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let RawBody(bytes) = RawBody::from_request(req, state).await?;
        decode_json(&bytes, "the JSON body does not decode")
            .map(Self)
            .map_err(ApiError)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SampleBatch {
    samples: Bounded<Sample, MAX_BATCH>,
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
        parse_samples_at_most(text, MAX_BATCH).map_err(|e| ApiError(e.into()))
    } else {
        let batch: SampleBatch =
            decode_json(body, "body is not {\"samples\": [...]} (or send text/csv)")?;
        Ok(batch.samples.0)
    }
}

/// The `Idempotency-Key` header, if any, as a batch key.
pub fn batch_key(headers: &HeaderMap) -> Result<Option<BatchKey>, ApiError> {
    let Some(value) = headers.get(IDEMPOTENCY_KEY) else {
        return Ok(None);
    };
    let value = value.to_str().map_err(|_| {
        ApiError(ServiceError::Field(crate::domain::FieldError::new(
            IDEMPOTENCY_KEY,
            "only visible ASCII characters",
        )))
    })?;
    Ok(BatchKey::parse(IDEMPOTENCY_KEY, value).map_err(ServiceError::from)?)
}

/// The header naming a batch, so a retry is stored once.
pub const IDEMPOTENCY_KEY: &str = "idempotency-key";

/// The acknowledgement of an ingest; a replay says so in a header too.
pub fn ingest_reply(ingested: Ingested) -> axum::response::Response {
    use axum::response::IntoResponse;
    let mut response = axum::Json(ingested).into_response();
    if ingested.replayed {
        response.headers_mut().insert(
            "idempotent-replayed",
            axum::http::HeaderValue::from_static("true"),
        );
    }
    response
}

/// A JSON number that must be a whole number from 0 below 2^64: JSON
/// Schema's integers include `7.0`, so the integral float form is taken
/// as well as `7`.
pub fn whole_number(field: &str, n: &serde_json::Number) -> Result<u64, FieldError> {
    n.as_u64()
        .or_else(|| {
            n.as_f64()
                // 2^64 itself is past the range.
                .filter(|f| f.fract() == 0.0 && *f >= 0.0 && *f < u64::MAX as f64)
                .map(|f| f as u64)
        })
        .ok_or_else(|| {
            FieldError::new(
                field,
                format!("must be a whole number from 0 to {}, got {n}", u64::MAX),
            )
        })
}

//! The one mapping from service errors to HTTP: RFC 9457 problem+json.

use axum::Json;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

use crate::service::ServiceError;

/// An RFC 9457 problem: the body of every error answer of the REST API.
#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub struct Problem {
    /// `about:blank`, where the status and title say what happened; for a
    /// numerical failure of the model on valid input (500),
    /// `tag:travd,2026:numerical-failure`.
    #[serde(rename = "type")]
    #[schema(rename = "type")]
    pub kind: &'static str,
    /// The status's short name (`invalid request`, `not found`, ...).
    pub title: String,
    /// The HTTP status.
    pub status: u16,
    /// What was wrong, for a person.
    pub detail: String,
    /// The request field whose value was refused (e.g.
    /// `indices.slip.lambda_threshold`, `samples[3].time`), when one was.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub field: Option<String>,
}

/// The media type of every error answer.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// The problem type of a numerical failure on valid input.
pub const NUMERICAL_FAILURE: &str = "tag:travd,2026:numerical-failure";

/// The answer: `status` with its problem body.
fn respond(
    kind: &'static str,
    status: StatusCode,
    title: &str,
    detail: String,
    field: Option<String>,
) -> Response {
    let body = Problem {
        kind,
        title: title.to_string(),
        status: status.as_u16(),
        detail,
        field,
    };
    (status, [(header::CONTENT_TYPE, PROBLEM_JSON)], Json(body)).into_response()
}

/// A problem+json answer made by the REST layer itself (media type, host).
pub fn problem(status: StatusCode, title: &str, detail: &str) -> Response {
    respond("about:blank", status, title, detail.to_string(), None)
}

/// A service error on its way to the client.
pub struct ApiError(pub ServiceError);

impl From<ServiceError> for ApiError {
    fn from(e: ServiceError) -> Self {
        Self(e)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, title) = match &self.0 {
            ServiceError::NotFound(_) | ServiceError::FieldNotFound(_) => {
                (StatusCode::NOT_FOUND, "not found")
            }
            ServiceError::Invalid(_)
            | ServiceError::Field(_)
            | ServiceError::Samples(_)
            | ServiceError::Engine(_) => (StatusCode::BAD_REQUEST, "invalid request"),
            ServiceError::NotReady(_) | ServiceError::NoSamples { .. } => {
                (StatusCode::CONFLICT, "model not ready")
            }
            ServiceError::Conflict(_) | ServiceError::FieldConflict(_) => {
                (StatusCode::CONFLICT, "conflict")
            }
            ServiceError::Exists(_) => (StatusCode::CONFLICT, "already exists"),
            ServiceError::Extrapolated(_) => {
                (StatusCode::UNPROCESSABLE_ENTITY, "extrapolation refused")
            }
            ServiceError::Unauthenticated(_) => (StatusCode::UNAUTHORIZED, "unauthenticated"),
            ServiceError::Forbidden(_) => (StatusCode::FORBIDDEN, "forbidden"),
            ServiceError::Unavailable(_) => (StatusCode::SERVICE_UNAVAILABLE, "unavailable"),
            ServiceError::StoreFull(_) => {
                (StatusCode::INSUFFICIENT_STORAGE, "insufficient storage")
            }
            ServiceError::TooLarge(_) => (StatusCode::PAYLOAD_TOO_LARGE, "too large"),
            ServiceError::Store(_) | ServiceError::Internal(_) => {
                (StatusCode::INTERNAL_SERVER_ERROR, "internal error")
            }
            ServiceError::Numerical(_) => (StatusCode::INTERNAL_SERVER_ERROR, "numerical failure"),
        };
        let detail = if let ServiceError::Numerical(e) = &self.0 {
            // Not the request's fault, and nothing secret: the client can
            // tell its operator which computation failed.
            tracing::error!(error = %e, "the model's numerics failed");
            self.0.to_string()
        } else if status == StatusCode::INTERNAL_SERVER_ERROR {
            // The cause goes to the log, not to the client.
            tracing::error!(error = %self.0, "request failed");
            "the server could not complete the request; see its log".to_string()
        } else {
            self.0.to_string()
        };
        // RFC 9457 extension member: which field, for clients that point
        // at it in a form.
        let field = match &self.0 {
            ServiceError::Field(f)
            | ServiceError::FieldNotFound(f)
            | ServiceError::FieldConflict(f)
            | ServiceError::Extrapolated(f) => Some(f.field.clone()),
            _ => None,
        };
        let kind = if matches!(self.0, ServiceError::Numerical(_)) {
            NUMERICAL_FAILURE
        } else {
            "about:blank"
        };
        let mut response = respond(kind, status, title, detail, field);
        if status == StatusCode::UNAUTHORIZED {
            response.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                header::HeaderValue::from_static("Bearer"),
            );
        }
        if matches!(
            status,
            StatusCode::SERVICE_UNAVAILABLE | StatusCode::INSUFFICIENT_STORAGE
        ) {
            response.headers_mut().insert(
                header::RETRY_AFTER,
                header::HeaderValue::from(crate::api::load::RETRY_AFTER_S),
            );
        }
        response
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use travd_engine::EngineError;

    async fn answer(e: EngineError) -> (StatusCode, serde_json::Value) {
        let response = ApiError(ServiceError::from(e)).into_response();
        let status = response.status();
        let body = axum::body::to_bytes(response.into_body(), 1 << 16)
            .await
            .expect("a body");
        (status, serde_json::from_slice(&body).expect("problem+json"))
    }

    #[tokio::test]
    async fn an_unreachable_or_full_store_asks_the_client_to_retry() {
        for (e, status) in [
            (
                ServiceError::Unavailable("retry".into()),
                StatusCode::SERVICE_UNAVAILABLE,
            ),
            (
                ServiceError::StoreFull("retry later".into()),
                StatusCode::INSUFFICIENT_STORAGE,
            ),
        ] {
            let response = ApiError(e).into_response();
            assert_eq!(response.status(), status);
            assert_eq!(response.headers()[header::RETRY_AFTER], "1");
        }
    }

    #[tokio::test]
    async fn a_numerical_failure_is_the_servers_with_its_own_problem_type() {
        for e in [
            EngineError::NotPositiveDefinite {
                size: 30,
                jitter: 1e-3,
            },
            EngineError::Eigen,
            EngineError::Optimisation {
                reason: "no finite objective".into(),
            },
        ] {
            let message = e.to_string();
            let (status, body) = answer(e).await;
            assert_eq!(status, StatusCode::INTERNAL_SERVER_ERROR);
            assert_eq!(body["type"], NUMERICAL_FAILURE);
            assert_eq!(body["title"], "numerical failure");
            assert_eq!(body["detail"], format!("numerical failure: {message}"));
        }
    }

    #[tokio::test]
    async fn an_input_the_engine_refuses_stays_the_clients() {
        let (status, body) = answer(EngineError::DimensionMismatch {
            what: "query points",
            expected: 1,
            got: 2,
        })
        .await;
        assert_eq!(status, StatusCode::BAD_REQUEST);
        assert_eq!(body["type"], "about:blank");
    }
}

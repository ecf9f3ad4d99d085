//! The one mapping from service errors to HTTP: RFC 9457 problem+json.

use axum::Json;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

use crate::service::ServiceError;

/// An RFC 9457 problem: the body of every error answer of the REST API.
#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub struct Problem {
    /// Always `about:blank`: the status and title say what happened.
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

impl Problem {
    fn new(status: StatusCode, title: &str, detail: String) -> Self {
        Self {
            kind: "about:blank",
            title: title.to_string(),
            status: status.as_u16(),
            detail,
            field: None,
        }
    }

    fn into_response(self) -> Response {
        let status = StatusCode::from_u16(self.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
        (
            status,
            [(header::CONTENT_TYPE, "application/problem+json")],
            Json(self),
        )
            .into_response()
    }
}

/// A problem+json answer made by the REST layer itself (media type, host).
pub fn problem(status: StatusCode, title: &str, detail: &str) -> Response {
    Problem::new(status, title, detail.to_string()).into_response()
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
            ServiceError::NotFound(_) => (StatusCode::NOT_FOUND, "not found"),
            ServiceError::Invalid(_)
            | ServiceError::Field(_)
            | ServiceError::Samples(_)
            | ServiceError::Engine(_) => (StatusCode::BAD_REQUEST, "invalid request"),
            ServiceError::NotReady(_) => (StatusCode::CONFLICT, "model not ready"),
            ServiceError::Conflict(_) => (StatusCode::CONFLICT, "conflict"),
            ServiceError::Exists(_) => (StatusCode::CONFLICT, "already exists"),
            ServiceError::Unauthenticated(_) => (StatusCode::UNAUTHORIZED, "unauthenticated"),
            ServiceError::Forbidden(_) => (StatusCode::FORBIDDEN, "forbidden"),
            ServiceError::Unavailable(_) => (StatusCode::SERVICE_UNAVAILABLE, "unavailable"),
            ServiceError::TooLarge(_) => (StatusCode::PAYLOAD_TOO_LARGE, "too large"),
            ServiceError::Store(_) | ServiceError::Internal(_) => {
                (StatusCode::INTERNAL_SERVER_ERROR, "internal error")
            }
        };
        let detail = if status == StatusCode::INTERNAL_SERVER_ERROR {
            // The cause goes to the log, not to the client.
            tracing::error!(error = %self.0, "request failed");
            "the server could not complete the request; see its log".to_string()
        } else {
            self.0.to_string()
        };
        let mut body = Problem::new(status, title, detail);
        if let ServiceError::Field(f) = &self.0 {
            // RFC 9457 extension member: which field, for clients that
            // point at it in a form.
            body.field = Some(f.field.clone());
        }
        let mut response = body.into_response();
        if status == StatusCode::UNAUTHORIZED {
            response.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                header::HeaderValue::from_static("Bearer"),
            );
        }
        response
    }
}

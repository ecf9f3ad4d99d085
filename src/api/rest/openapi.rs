//! `GET /openapi.json`: the OpenAPI 3.1 document of the REST API. It is
//! written by hand next to the routes; the API tests check every documented
//! path is served and validate real responses against its schemas.

use axum::http::header;
use axum::response::IntoResponse;

/// The document, as served.
pub const DOCUMENT: &str = include_str!("openapi.json");

/// Serves [`DOCUMENT`].
pub async fn document() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "application/json")], DOCUMENT)
}

//! What a request must be before any handler reads it: a body of a media
//! type travd reads, and, while access control is off, addressed to this
//! machine. A web page may POST `text/plain` cross-site without a
//! preflight, and a rebinding DNS name may point a browser at loopback;
//! neither reaches a handler.

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{HeaderMap, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::error::problem;
use crate::api::auth::Auth;

/// The media types of request bodies: none a browser may send to another
/// site without asking first (`text/plain` is one it may).
pub const BODY_TYPES: [&str; 5] = [
    "application/json",
    "text/csv",
    "application/x-ndjson",
    ASCII_GRID,
    GEOTIFF,
];

/// An ESRI ASCII grid (a map's heights).
pub const ASCII_GRID: &str = "text/x-ascii-grid";
/// A GeoTIFF (a map's heights).
pub const GEOTIFF: &str = "image/tiff";

/// Host names that are this machine; the only ones served without tokens.
const LOCAL_HOSTS: [&str; 3] = ["localhost", "127.0.0.1", "[::1]"];

fn media_type(headers: &HeaderMap) -> Option<String> {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .map(|v| {
            v.split(';')
                .next()
                .unwrap_or("")
                .trim()
                .to_ascii_lowercase()
        })
}

fn has_body(headers: &HeaderMap) -> bool {
    headers.contains_key(header::TRANSFER_ENCODING)
        || headers
            .get(header::CONTENT_LENGTH)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|v| v.trim() != "0")
}

/// The host name of a `Host` value or an `Origin` URL, without the port.
fn host_name(authority: &str) -> &str {
    let authority = authority
        .split_once("://")
        .map_or(authority, |(_, rest)| rest)
        .split('/')
        .next()
        .unwrap_or("");
    if authority.starts_with('[') {
        return authority.split_inclusive(']').next().unwrap_or(authority);
    }
    authority.rsplit_once(':').map_or(authority, |(h, _)| h)
}

fn is_local(authority: &str) -> bool {
    let host = host_name(authority).to_ascii_lowercase();
    LOCAL_HOSTS.contains(&host.as_str())
}

/// 415 for a body of another media type; without tokens, 421 for a
/// foreign `Host` and 403 for a foreign `Origin`.
pub async fn admit(State(auth): State<Arc<Auth>>, request: Request, next: Next) -> Response {
    let headers = request.headers();
    let writes = matches!(
        *request.method(),
        Method::POST | Method::PUT | Method::PATCH
    );
    if writes {
        match media_type(headers) {
            Some(t) if BODY_TYPES.contains(&t.as_str()) => {}
            None if !has_body(headers) => {}
            other => {
                let got = other.unwrap_or_else(|| "none".into());
                return problem(
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                    "unsupported media type",
                    &format!(
                        "a request body is one of {}; got {got}",
                        BODY_TYPES.join(", ")
                    ),
                )
                .into_response();
            }
        }
    }
    if !auth.enabled() {
        let host = headers
            .get(header::HOST)
            .and_then(|v| v.to_str().ok())
            .or_else(|| request.uri().authority().map(|a| a.as_str()));
        if let Some(host) = host.filter(|h| !is_local(h)) {
            return problem(
                StatusCode::MISDIRECTED_REQUEST,
                "misdirected request",
                &format!(
                    "without API tokens travd answers only requests addressed to this machine (localhost), not {host:?}; configure tokens to serve other names"
                ),
            )
            .into_response();
        }
        if let Some(origin) = headers
            .get(header::ORIGIN)
            .and_then(|v| v.to_str().ok())
            .filter(|o| !is_local(o))
        {
            return problem(
                StatusCode::FORBIDDEN,
                "forbidden",
                &format!("without API tokens travd refuses requests from pages of {origin:?}"),
            )
            .into_response();
        }
    }
    next.run(request).await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_names_with_and_without_ports_and_schemes() {
        for local in [
            "localhost",
            "localhost:8080",
            "127.0.0.1:9",
            "[::1]:80",
            "http://localhost:8080",
            "http://127.0.0.1",
        ] {
            assert!(is_local(local), "{local}");
        }
        for foreign in [
            "evil.example:8080",
            "localhost.evil.example",
            "http://10.0.0.1:8080",
            "127.0.0.2",
        ] {
            assert!(!is_local(foreign), "{foreign}");
        }
    }
}

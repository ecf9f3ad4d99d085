//! The `Warning` header of an answer that holds extrapolated points.

use axum::http::header::WARNING;
use axum::http::{HeaderMap, HeaderValue};

/// An RFC 7234 `Warning` (code 299, "miscellaneous persistent warning")
/// naming the points (or a route's segments) no data surrounds, so that a
/// client that reads only headers still learns of them; no header when
/// there are none.
pub(super) fn extrapolation_warning(what: &str, extrapolated: &[usize]) -> HeaderMap {
    let mut headers = HeaderMap::new();
    if extrapolated.is_empty() {
        return headers;
    }
    let shown: Vec<String> = extrapolated.iter().take(20).map(usize::to_string).collect();
    let more = if extrapolated.len() > 20 { ", ..." } else { "" };
    let text = format!(
        "299 travd \"extrapolated: {what} {}{more} lie outside the target's samples and every source's data\"",
        shown.join(", ")
    );
    if let Ok(value) = HeaderValue::from_str(&text) {
        headers.insert(WARNING, value);
    }
    headers
}

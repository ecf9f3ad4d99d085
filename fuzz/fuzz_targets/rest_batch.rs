//! The REST sample-batch decoder (JSON or CSV by content type), as a
//! request body reaches it: it answers samples or an error, never panics,
//! a CSV batch it accepts holds only samples with valid values (the owner
//! labels them), and parsing a batch for an owner never panics either.
#![no_main]

use axum::body::Bytes;
use axum::http::{HeaderMap, HeaderValue, header};
use libfuzzer_sys::fuzz_target;
use travd::api::rest::body::parse_batch;
use travd::domain::{Batch, Owner};

fuzz_target!(|data: &[u8]| {
    // The first byte picks the content type; the rest is the body.
    let Some((&kind, body)) = data.split_first() else {
        return;
    };
    let mut headers = HeaderMap::new();
    let csv = kind % 2 == 0;
    let content_type = if csv { "text/csv" } else { "application/json" };
    headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    if let Ok(samples) = parse_batch(&headers, &Bytes::copy_from_slice(body)) {
        if csv {
            for s in &samples {
                assert!(
                    s.validate_values().is_ok(),
                    "the CSV parser passed an invalid sample: {s:?}"
                );
            }
        }
        if let Ok(batch) = Batch::parse(Owner::Mission("m1"), samples) {
            for s in batch.samples() {
                assert!(s.validate().is_ok(), "a parsed batch holds {s:?}");
            }
        }
    }
});

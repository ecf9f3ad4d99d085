//! The API contract from outside (issue 16): what a client generated from
//! `/openapi.json` or the protos can rely on, against the real binary.

#[path = "../common/server.rs"]
mod server;

mod request_ids;
mod typed_model;

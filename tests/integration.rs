//! travd's integration tests, in one binary so that the suites are built
//! once and run side by side: `cargo test --test integration <suite>::`
//! runs one of them (`limits::soak`, say).
//!
//! - `api`: the REST and gRPC service in-process over real sockets.
//! - `browser`: the dashboard in headless Chromium (ignored: run by
//!   `tests/browser/run.sh`, which installs Chromium).
//! - `cli`, `contract`, `crash`, `limits`, `scale`: the real binary from
//!   outside (the soak, which must run alone, is `tests/soak/`).
//! - `engine`, `processing`: the library's public API.
//! - `replicas`: two servers on one PostgreSQL database (ignored: run by
//!   `tests/postgres/run.sh`).

mod common;

mod api;
mod browser;
mod cli;
mod contract;
mod crash;
mod engine;
mod limits;
mod processing;
mod replicas;
mod scale;

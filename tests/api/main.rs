//! The REST service over a real socket: the app on 127.0.0.1:0 with a fresh
//! store, driven by a real HTTP client.

mod helpers;
use travd_test_support::scratch;
use travd_test_support::sse;

mod access;
mod bad_input;
mod corrections;
mod events;
mod features;
mod full_mission;
mod grpc;
mod hardening;
mod ingest;
mod invalid_values;
mod library;
mod map_layers;
mod migration;
mod mirror;
mod missions;
mod planning;
mod quarantine;
mod routes;
mod sampling;
mod sparse_sources;
mod telemetry;
mod tls;

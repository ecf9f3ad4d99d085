//! travd: terrain traversability prediction for off-road vehicles by
//! multi-source transfer Gaussian process regression.

#![warn(clippy::too_many_lines)]

pub mod api;
pub mod app;
pub mod cli;
pub mod demo;
pub mod domain;
pub mod evaluation;
pub mod memory;
pub mod processing;
pub mod report;
pub mod samples;
pub mod service;
pub mod store;
pub mod trace_export;

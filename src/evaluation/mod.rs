//! The paper's evaluation protocols (method.md §7) as pure functions from a
//! sample library to result tables. Writing files and drawing figures is the
//! caller's business.

pub mod context;
pub mod curves;
pub mod feature_comparison;
pub mod leave_one_out;
pub mod planning;
pub mod protocol;
pub mod reference_models;
pub mod risk_classification;
pub mod sampling;
pub mod scoring;
pub mod source_count;
pub mod target_comparison;
pub mod training_range;

use thiserror::Error;

use crate::samples::SampleError;
use travd_engine::base::error::EngineError;

/// Why an evaluation could not run.
#[derive(Debug, Error)]
pub enum EvaluationError {
    /// The library lacks data a protocol needs.
    #[error(transparent)]
    Samples(#[from] SampleError),
    /// The engine refused.
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// A protocol names a surface the library does not have.
    #[error("the library has no domain {0:?}, which this evaluation needs")]
    MissingDomain(String),
    /// A surface lacks the samples a protocol needs.
    #[error("{0}")]
    Invalid(String),
}

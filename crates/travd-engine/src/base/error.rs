//! The engine's typed errors: every bad input and every numerical failure has
//! a variant, so no caller ever has to inspect a NaN to learn something failed.

use thiserror::Error;

/// Everything the numerical core can refuse or fail at.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum EngineError {
    /// The caller stopped the work (see [`super::cancel`]).
    #[error("the work was cancelled")]
    Cancelled,
    /// A set that must hold samples holds none.
    #[error("{what} is empty")]
    Empty {
        /// Which set was empty.
        what: &'static str,
    },
    /// A value that must be finite is NaN or infinite.
    #[error("{what} has a non-finite value at index {index}")]
    NonFinite {
        /// Which quantity held the value.
        what: &'static str,
        /// Position of the first offending value.
        index: usize,
    },
    /// Two things that must agree in size do not.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What was being combined.
        what: &'static str,
        /// The size required.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// All outputs are equal, so they cannot be normalised.
    #[error("the outputs of {what} have zero variance; a GP cannot be normalised on them")]
    ZeroVariance {
        /// Which set was constant.
        what: &'static str,
    },
    /// A similarity coefficient outside [-1, 1].
    #[error("similarity lambda = {value} is outside [-1, 1]")]
    LambdaOutOfRange {
        /// The offending value.
        value: f64,
    },
    /// A parameter outside its admissible range.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Why it was refused.
        reason: String,
    },
    /// No source's similarity reaches the threshold, so the mixture of
    /// eq. 13 would have no component at all.
    #[error(
        "no source domain reaches the similarity threshold {threshold} (best lambda {best_lambda:.3}); no transfer model is possible"
    )]
    NoSourceAboveThreshold {
        /// The threshold lam_th.
        threshold: f64,
        /// The largest lambda any source reached.
        best_lambda: f64,
    },
    /// The covariance matrix stayed non positive definite even with the
    /// largest jitter allowed.
    #[error(
        "covariance matrix of size {size} is not positive definite even with jitter {jitter:e}"
    )]
    NotPositiveDefinite {
        /// Matrix dimension.
        size: usize,
        /// Largest jitter tried.
        jitter: f64,
    },
    /// An eigendecomposition did not converge.
    #[error("eigendecomposition failed to converge")]
    Eigen,
    /// The optimiser never found a finite objective.
    #[error("hyperparameter optimisation failed: {reason}")]
    Optimisation {
        /// What went wrong.
        reason: String,
    },
    /// A model export that cannot be turned back into a model.
    #[error("invalid model export: {reason}")]
    InvalidExport {
        /// What is wrong with it.
        reason: String,
    },
}

impl EngineError {
    /// Whether the numerics failed (a factorisation, an eigendecomposition
    /// or the optimiser) rather than the input being wrong: a fault of the
    /// computation, not of the request.
    pub fn is_numerical(&self) -> bool {
        matches!(
            self,
            Self::NotPositiveDefinite { .. } | Self::Eigen | Self::Optimisation { .. }
        )
    }
}

/// Result type of the engine.
pub type Result<T> = std::result::Result<T, EngineError>;

/// Checks that every value is finite, naming the first that is not.
pub fn ensure_finite(what: &'static str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(EngineError::NonFinite { what, index }),
        None => Ok(()),
    }
}

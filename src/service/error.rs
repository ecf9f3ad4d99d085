//! The service's one error type, mapped once to HTTP (and later gRPC).

use thiserror::Error;

use crate::domain::{BatchError, FieldError};
use crate::samples::SampleError;
use crate::store::StoreError;
use travd_engine::base::error::EngineError;

/// Why a use case failed.
#[derive(Debug, Error)]
pub enum ServiceError {
    /// No such domain, mission or model.
    #[error("{0} not found")]
    NotFound(String),
    /// A field of the request names a domain, mission or index that does
    /// not exist (an unknown source, say).
    #[error("not found: {0}")]
    FieldNotFound(FieldError),
    /// The request is malformed or inconsistent; nothing was stored.
    #[error("invalid request: {0}")]
    Invalid(String),
    /// A field of the request holds a value the domain forbids; nothing
    /// was stored.
    #[error("invalid request: {0}")]
    Field(#[from] FieldError),
    /// The request asks for more than the service takes in one go.
    #[error("too large: {0}")]
    TooLarge(String),
    /// The name is taken.
    #[error("{0} already exists")]
    Exists(String),
    /// The request conflicts with the state of what it names (a domain a
    /// mission still uses, a mission with nothing to promote).
    #[error("conflict: {0}")]
    Conflict(String),
    /// No valid credentials.
    #[error("unauthenticated: {0}")]
    Unauthenticated(String),
    /// Valid credentials without the needed scope.
    #[error("forbidden: {0}")]
    Forbidden(String),
    /// A field of the request names something whose state does not allow
    /// it (a source domain without samples of a modelled index).
    #[error("conflict: {0}")]
    FieldConflict(FieldError),
    /// A query asked to be refused at a point no data surrounds
    /// (method.md §12), and one was.
    #[error("extrapolation refused: {0}")]
    Extrapolated(FieldError),
    /// The model is not ready to answer.
    #[error("model not ready: {0}")]
    NotReady(String),
    /// A source domain holds no samples of an index a model needs.
    #[error("model not ready: domain {domain} has no {index} samples")]
    NoSamples {
        /// The domain.
        domain: String,
        /// The index's name.
        index: &'static str,
    },
    /// Samples were refused; nothing was stored.
    #[error(transparent)]
    Samples(SampleError),
    /// The engine refused the input.
    #[error(transparent)]
    Engine(EngineError),
    /// The engine's numerics failed on valid input (a factorisation, an
    /// eigendecomposition, the optimiser).
    #[error("numerical failure: {0}")]
    Numerical(EngineError),
    /// Persistence failed.
    #[error(transparent)]
    Store(StoreError),
    /// The service could not answer in time; retry.
    #[error("unavailable: {0}")]
    Unavailable(String),
    /// The store cannot take writes: its disk is full. Nothing was
    /// written; retry once space is freed.
    #[error("insufficient storage: {0}")]
    StoreFull(String),
    /// A background task died.
    #[error("internal: {0}")]
    Internal(String),
}

impl From<EngineError> for ServiceError {
    fn from(e: EngineError) -> Self {
        if e.is_numerical() {
            Self::Numerical(e)
        } else {
            Self::Engine(e)
        }
    }
}

impl From<SampleError> for ServiceError {
    /// Too many samples is a size limit (413), like an oversized batch.
    fn from(e: SampleError) -> Self {
        match e {
            SampleError::TooMany { .. } => Self::TooLarge(e.to_string()),
            e => Self::Samples(e),
        }
    }
}

/// What a client is told when the store cannot be reached.
const STORE_UNREACHABLE: &str =
    "the store cannot be reached now; nothing was written: retry (see Retry-After)";

/// What a client is told when the store's disk is full.
const STORE_FULL: &str =
    "the store's disk is full; nothing was written: retry once the operator frees space";

impl From<StoreError> for ServiceError {
    /// A reused batch key is the client's conflict, and a write to a
    /// deleted mission finds nothing, not a store failure.
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::KeyReused(_) => Self::Conflict(e.to_string()),
            StoreError::NoMission(id) => Self::NotFound(format!("mission {id:?}")),
            StoreError::Unsupported(what) => Self::Conflict(what),
            // Why goes to the log and, for operators, to readiness; the
            // client is told to come back.
            StoreError::Unavailable(why) => {
                tracing::debug!(reason = %why, "a request found the store unreachable");
                Self::Unavailable(STORE_UNREACHABLE.into())
            }
            StoreError::Full(why) => {
                tracing::warn!(reason = %why, "a write found the store's disk full");
                Self::StoreFull(STORE_FULL.into())
            }
            e => Self::Store(e),
        }
    }
}

impl From<BatchError> for ServiceError {
    fn from(e: BatchError) -> Self {
        match e {
            BatchError::TooLarge(_) => Self::TooLarge(e.to_string()),
            BatchError::Field(f) => Self::Field(f),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_store_that_cannot_take_the_write_tells_the_client_to_retry_without_its_cause() {
        let unreachable = ServiceError::from(StoreError::Unavailable(
            "PostgreSQL: connection refused".into(),
        ));
        assert!(matches!(unreachable, ServiceError::Unavailable(_)));
        let full = ServiceError::from(StoreError::Full("No space left on device".into()));
        assert!(matches!(full, ServiceError::StoreFull(_)));
        for e in [unreachable, full] {
            let told = e.to_string();
            assert!(told.contains("nothing was written"), "{told}");
            assert!(
                !told.contains("refused") && !told.contains("device"),
                "{told}"
            );
        }
    }
}

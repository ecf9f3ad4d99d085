//! The one error a parse gives: which field, and what is wrong with it.

use thiserror::Error;

/// A wire value that does not make a domain value. `field` is the path a
/// client knows (`indices.slip.lambda_threshold`, `samples[3].time`), the
/// same whichever transport carried it.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{field}: {reason}")]
pub struct FieldError {
    /// Path of the offending field.
    pub field: String,
    /// What is wrong, with the value where it helps.
    pub reason: String,
}

impl FieldError {
    /// An error in `field`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The same error seen from an enclosing field: `samples[3]` + `time`
    /// gives `samples[3].time`.
    pub fn within(self, parent: &str) -> Self {
        Self {
            field: if self.field.is_empty() {
                parent.to_string()
            } else {
                format!("{parent}.{}", self.field)
            },
            reason: self.reason,
        }
    }
}

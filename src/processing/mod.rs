//! From raw rover logs to samples (method.md §1): pure code, no I/O. A log
//! is a stream of time-stamped records (wheel encoders, motor voltage and
//! current, visual-inertial pose, registered point clouds); a vehicle
//! profile says how to read them; windows of `dt` seconds become samples,
//! and a window that cannot give a sound one is skipped with its reason.

pub mod records;
pub mod synthetic;
pub mod vehicle;
pub mod window;

use thiserror::Error;

pub use records::{Record, parse_log};
pub use vehicle::VehicleProfile;
pub use window::{ProcessingReport, Processor, SkipReason, WindowOutcome, process};

/// Default window length (s).
pub const DEFAULT_WINDOW_S: f64 = 1.0;

/// Why a log or profile cannot be processed at all.
#[derive(Debug, Error)]
pub enum ProcessingError {
    /// A line of the log does not parse or holds bad values.
    #[error("log line {line}: {reason}")]
    Log {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A streamed record holds bad values.
    #[error("record: {0}")]
    Record(String),
    /// The vehicle profile is malformed or inconsistent.
    #[error("vehicle profile: {0}")]
    Profile(String),
}

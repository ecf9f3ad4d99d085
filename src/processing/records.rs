//! The raw log format: JSON lines, one record per message, each with a
//! `channel` and a time `t` in seconds (any epoch, one clock per traverse).
//!
//! ```text
//! {"channel":"encoder","t":12.30,"wheel":"front_left","counts":40960}
//! {"channel":"motor","t":12.30,"motor":"front_right","voltage":24.1,"current":1.8}
//! {"channel":"pose","t":12.33,"position":[1.2,0.4,0.1],"orientation":[1,0,0,0]}
//! {"channel":"cloud","t":12.00,"points":[[1.0,0.2,0.05],[1.1,0.2,0.06]]}
//! ```
//!
//! Encoder counts are cumulative; `orientation` is a unit quaternion
//! `[w, x, y, z]` from the vehicle frame (x forward, y left, z up) to the
//! world frame; cloud points are registered in the world frame (z up).

use serde::{Deserialize, Serialize};

use super::ProcessingError;

/// One logged message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "channel", rename_all = "snake_case")]
pub enum Record {
    /// Cumulative encoder counts of one wheel.
    Encoder {
        /// Time (s).
        t: f64,
        /// Wheel name, as in the vehicle profile.
        wheel: String,
        /// Cumulative counts.
        counts: i64,
    },
    /// Voltage and current of one motor.
    Motor {
        /// Time (s).
        t: f64,
        /// Motor name, as in the vehicle profile.
        motor: String,
        /// Volts.
        voltage: f64,
        /// Amperes.
        current: f64,
    },
    /// Visual-inertial pose of the vehicle frame.
    Pose {
        /// Time (s).
        t: f64,
        /// World position (m).
        position: [f64; 3],
        /// Unit quaternion `[w, x, y, z]`, vehicle to world.
        orientation: [f64; 4],
    },
    /// A registered point cloud.
    Cloud {
        /// Time (s).
        t: f64,
        /// World points (m).
        points: Vec<[f64; 3]>,
    },
}

/// Largest record time magnitude accepted: Unix seconds for the next 1,000
/// years fit, and the spacing of f64 there (~2e-5 s) stays far below any
/// window, so windows always advance.
pub const MAX_TIME_S: f64 = 1e11;

impl Record {
    /// The record's time.
    pub fn time(&self) -> f64 {
        match self {
            Self::Encoder { t, .. }
            | Self::Motor { t, .. }
            | Self::Pose { t, .. }
            | Self::Cloud { t, .. } => *t,
        }
    }

    /// The record `by` seconds later (a log's own clock moved onto Unix
    /// time).
    pub fn shifted(mut self, by: f64) -> Self {
        match &mut self {
            Self::Encoder { t, .. }
            | Self::Motor { t, .. }
            | Self::Pose { t, .. }
            | Self::Cloud { t, .. } => *t += by,
        }
        self
    }

    /// Checks the numbers are finite, the time within [`MAX_TIME_S`] of
    /// zero and the quaternion of unit norm.
    pub fn validate(&self) -> Result<(), String> {
        let t = self.time();
        if t.is_finite() && t.abs() > MAX_TIME_S {
            return Err(format!(
                "time {t} s is beyond +-{MAX_TIME_S:e} s (mission or Unix seconds expected)"
            ));
        }
        let finite = |what: &str, values: &[f64]| {
            if values.iter().all(|v| v.is_finite()) {
                Ok(())
            } else {
                Err(format!("{what} is not finite"))
            }
        };
        match self {
            Self::Encoder { t, .. } => finite("t", &[*t]),
            Self::Motor {
                t,
                voltage,
                current,
                ..
            } => finite("motor values", &[*t, *voltage, *current]),
            Self::Pose {
                t,
                position,
                orientation,
            } => {
                finite("pose", &[*t])?;
                finite("position", position)?;
                finite("orientation", orientation)?;
                let norm = orientation.iter().map(|v| v * v).sum::<f64>().sqrt();
                if (norm - 1.0).abs() > 1e-3 {
                    return Err(format!("orientation has norm {norm}, not 1"));
                }
                Ok(())
            }
            Self::Cloud { t, points } => {
                finite("t", &[*t])?;
                if points.iter().flatten().all(|v| v.is_finite()) {
                    Ok(())
                } else {
                    Err("a cloud point is not finite".into())
                }
            }
        }
    }
}

/// Parses a JSON-lines log; blank lines are skipped, a bad line is an error
/// naming it.
pub fn parse_log(text: &str) -> Result<Vec<Record>, ProcessingError> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, line)| {
            let record: Record = serde_json::from_str(line).map_err(|e| ProcessingError::Log {
                line: i + 1,
                reason: e.to_string(),
            })?;
            record.validate().map_err(|reason| ProcessingError::Log {
                line: i + 1,
                reason,
            })?;
            Ok(record)
        })
        .collect()
}

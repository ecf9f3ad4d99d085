//! Query parameters' defaults, declared once for both transports.

use crate::samples::Index;

use super::field::FieldError;

/// Slip's risk threshold of `p_risk` when a prediction or curve names none.
pub const DEFAULT_SLIP_THRESHOLD: f64 = 0.6;

/// The threshold `p_risk` is computed at when a request names none: slip
/// has a customary one; power, in watts, has none that fits every rover, so
/// its `p_risk` is given only for a threshold the client names.
pub fn default_y_threshold(index: Index) -> Option<f64> {
    match index {
        Index::Slip => Some(DEFAULT_SLIP_THRESHOLD),
        Index::Power => None,
    }
}
/// The index a curve is drawn for when none is named.
pub const DEFAULT_CURVE_INDEX: Index = Index::Slip;
/// A curve's first pitch (degrees) when none is given.
pub const DEFAULT_CURVE_FROM: f64 = 0.0;
/// A curve's last pitch (degrees) when none is given.
pub const DEFAULT_CURVE_TO: f64 = 30.0;
/// A curve's pitch step (degrees) when none is given.
pub const DEFAULT_CURVE_STEP: f64 = 0.5;

/// Parses an index name.
pub fn parse_index(field: &str, s: &str) -> Result<Index, FieldError> {
    Index::parse(s)
        .map_err(|_| FieldError::new(field, format!("{s:?} is not an index (known: slip, power)")))
}

/// Most coordinates a query point may carry on the wire (more than any
/// mission's features; the exact count is checked against the mission).
pub const MAX_POINT_COORDINATES: usize = 16;

/// How much of each point's mixture an answer lists.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum PointDetail {
    /// The summary: mean, variances, interval, risk and support; the
    /// mixture's make-up is the answer's per-source summary.
    #[default]
    Summary,
    /// The summary and every component of the point's mixture.
    Components,
}

impl PointDetail {
    /// `Components` when the client asks for them.
    pub fn with_components(asked: bool) -> Self {
        if asked {
            Self::Components
        } else {
            Self::Summary
        }
    }
}

/// What a query does with a point no data surrounds (method.md §12).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum OnExtrapolation {
    /// Answer it, flagged `extrapolated` and listed in the answer.
    #[default]
    Answer,
    /// Refuse the whole query, naming the first such point.
    Refuse,
}

impl OnExtrapolation {
    /// Parses the wire name; the empty string is the default.
    pub fn parse(field: &str, s: &str) -> Result<Self, FieldError> {
        match s {
            "" | "answer" => Ok(Self::Answer),
            "refuse" => Ok(Self::Refuse),
            other => Err(FieldError::new(
                field,
                format!("{other:?} is not a choice (known: answer, refuse)"),
            )),
        }
    }
}

//! What a request for suggestions answers (method.md §14): each pick with
//! its score and the two terms that make it, its own risk and where it
//! stands on the model's data.

use serde::Serialize;

use super::prediction_views::PointSupport;

/// One suggested input.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SampleSuggestion {
    /// The input, one value per mission feature.
    pub x: Vec<f64>,
    /// `information + variance_reduction`: what a sample there is
    /// expected to teach the model, given the picks before it.
    pub score: f64,
    /// Nats a sample there is expected to carry about which mixture
    /// component (which sources, at which lambda) holds (method.md §14.1).
    pub information: f64,
    /// The expected share of the predictive variance at the inputs of
    /// interest a sample there removes, in [0, 1] (method.md §14.2).
    pub variance_reduction: f64,
    /// P(y >= y_threshold) there under the current model: at most the
    /// request's `max_p_unsafe`.
    pub p_risk: f64,
    /// Where the input stands on the model's data.
    pub support: PointSupport,
}

/// The suggestions, best first.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SamplingAdvice {
    /// Version of the model that scored them.
    pub model_version: u64,
    /// The threshold the safety bound was judged at.
    pub y_threshold: f64,
    /// Candidates scored.
    pub candidates: usize,
    /// Candidates within the safety bound, which alone may be suggested.
    pub safe_candidates: usize,
    /// Inputs of interest the variance term was judged at.
    pub interest_points: usize,
    /// Best first; each scored after the picks before it (method.md
    /// §14.3). Fewer than asked when fewer candidates are safe.
    pub suggestions: Vec<SampleSuggestion>,
}

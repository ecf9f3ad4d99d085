//! What the use cases take and give: plain data the transports translate.

use serde::{Deserialize, Serialize};

use crate::domain::{DomainName, VersionInfo};
use crate::samples::{Index, Sample};

use super::model_views::{DataView, ModelDetail};
use super::models::ModelStatus;
use super::prediction_views::{
    Kernel, Normalization, PointSummary, PointSupport, RiskLabel, SourceSummary,
};

/// A domain as listed.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct DomainSummary {
    /// Name.
    pub name: DomainName,
    /// Description.
    pub description: String,
    /// Measured samples.
    pub n_samples: usize,
    /// Anchors.
    pub n_anchors: usize,
    /// Provenance.
    pub provenance: Option<String>,
    /// Data version (changes with every change of anchors or samples).
    pub data_version: u64,
}

/// A model as the API shows it.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct ModelView {
    /// Version (0 before the first model).
    pub version: u64,
    /// Status.
    pub status: ModelStatus,
    /// Target samples of the current version.
    pub trained_on: usize,
    /// Why training failed or could not run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// When the current version was trained (seconds since the Unix epoch;
    /// RFC 3339 in JSON).
    #[serde(
        skip_serializing_if = "Option::is_none",
        serialize_with = "crate::domain::time::option_unix_as_rfc3339"
    )]
    #[schema(value_type = Option<String>, format = DateTime)]
    pub trained_at: Option<f64>,
    /// The versions trained, oldest first (the oldest are dropped past a
    /// limit).
    pub history: Vec<VersionInfo>,
    /// The mission's default sources the current version does not use:
    /// they held no samples of this index when it was trained.
    pub left_out: Vec<String>,
    /// The model export, without or with training data.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub model: Option<ModelDetail>,
}

/// Predictions at query points.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Prediction {
    /// Version of the model that answered.
    pub model_version: u64,
    /// One per point.
    pub points: Vec<PointSummary>,
    /// Each source's total weight and weight-averaged lambda.
    pub sources: Vec<SourceSummary>,
    /// The positions of the points no data surrounds (their `support`
    /// says `extrapolated`).
    pub extrapolated: Vec<usize>,
}

/// Risk at one point.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct PointRisk {
    /// Features.
    pub x: Vec<f64>,
    /// P(y >= y_threshold).
    pub p_risk: f64,
    /// High or Low at p_threshold.
    pub label: RiskLabel,
    /// CVaR at the requested level, when asked.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cvar: Option<f64>,
    /// Where the point stands on the model's data.
    pub support: PointSupport,
}

/// Risk at query points.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct RiskAnswer {
    /// Version of the model that answered.
    pub model_version: u64,
    /// One per point.
    pub points: Vec<PointRisk>,
    /// The positions of the points no data surrounds.
    pub extrapolated: Vec<usize>,
}

/// A domain's reference GPR as the API shows it.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct ReferenceView {
    /// Domain.
    pub domain: DomainName,
    /// Index.
    pub index: Index,
    /// Where the fit for the domain's current data is.
    pub status: ModelStatus,
    /// The domain's current data version.
    pub data_version: u64,
    /// The data version the shown model was fitted on (older than
    /// `data_version` while a refit runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub version: Option<u64>,
    /// Why the last fit failed or could not run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The shown model, once there is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<ReferenceModelView>,
}

/// A fitted reference GPR.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct ReferenceModelView {
    /// When it was fitted (seconds since the Unix epoch; RFC 3339 in JSON).
    #[serde(serialize_with = "crate::domain::time::unix_as_rfc3339")]
    #[schema(value_type = String, format = DateTime)]
    pub fitted_at: f64,
    /// Kernel hyperparameters (normalised units).
    pub hyperparameters: Kernel,
    /// Output normalisation.
    pub normalization: Normalization,
    /// Noise variance (normalised units).
    pub noise_variance: f64,
    /// Log marginal likelihood (normalised units).
    pub log_marginal_likelihood: f64,
    /// Training samples, anchors included.
    pub n_training: usize,
    /// Basis functions of a sparse reference (method.md §9); absent when
    /// it is exact.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sparse_basis: Option<usize>,
    /// The training set of an exact reference, when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub data: Option<DataView>,
}

/// What `promote` is asked.
#[derive(Debug, Clone, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Promotion {
    /// Name of the new source domain.
    #[schema(value_type = crate::domain::DomainName)]
    pub domain: String,
    /// Its description (default: says where it came from).
    #[serde(default)]
    #[schema(nullable = false)]
    pub description: Option<String>,
}

/// A predictive curve over a pitch range, for dashboards.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Curve {
    /// Index.
    pub index: Index,
    /// Version of the model that answered.
    pub model_version: u64,
    /// Risk threshold used for `p_risk`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub y_threshold: Option<f64>,
    /// One per grid point.
    pub points: Vec<PointSummary>,
    /// The positions of the grid points no data surrounds.
    pub extrapolated: Vec<usize>,
}

/// A reference GPR's predictive curve over a pitch range, for dashboards.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct ReferenceCurve {
    /// Source domain.
    pub domain: DomainName,
    /// Index.
    pub index: Index,
    /// Domain data version the shown fit was made on.
    pub data_version: u64,
    /// One per grid point.
    pub points: Vec<ReferencePoint>,
}

/// The reference GPR at one point.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct ReferencePoint {
    /// Features.
    pub x: Vec<f64>,
    /// Predictive mean.
    pub mean: f64,
    /// Predictive standard deviation of an observation.
    pub sd: f64,
}

/// One page of a mission's samples.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct SamplePage {
    /// The samples, in arrival order.
    pub samples: Vec<Sample>,
    /// Cursor of the next page (`?after=`), absent on the last one.
    pub next: Option<u64>,
    /// Samples the mission holds in all.
    pub total: usize,
}

/// A stored record the service does not serve because it does not decode.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct QuarantinedRecord {
    /// What kind of record (`missions`, `domains`, `mission_models`, ...).
    pub kind: &'static str,
    /// Its key: a mission id, a domain name, `owner/index`.
    pub key: String,
    /// Why it does not decode.
    pub reason: String,
}

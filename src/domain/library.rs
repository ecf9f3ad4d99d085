//! A source domain of the library and the fitted models travd keeps.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::samples::{Index, Sample};
use travd_engine::export::{GpExport, ModelExport};

use super::names::{DomainName, MissionId};

/// A source domain: a surface of past traverses.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SourceDomain {
    /// Name.
    pub name: DomainName,
    /// Free text.
    pub description: String,
    /// Artificial anchor samples (method.md §1), kept apart from measurements.
    pub anchors: Vec<Sample>,
    /// Where the data came from, e.g. the mission it was promoted from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub provenance: Option<String>,
    /// Changes whenever the domain's anchors or samples change (a store-wide
    /// monotonic id, so a domain deleted and made again never reuses one).
    pub data_version: u64,
}

/// A domain's reference GPR for one index, fitted on one data version.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceFit {
    /// Domain.
    pub domain: DomainName,
    /// Index.
    pub index: Index,
    /// The domain data version it was fitted on.
    pub data_version: u64,
    /// When it was fitted (seconds since the Unix epoch).
    pub fitted_at: f64,
    /// The GP and its training set (or a sparse GP's summary).
    pub model: GpExport,
    /// Measured samples, in arrival order, the model is conditioned on: a
    /// sparse reference is updated from the next one on.
    pub samples_seen: usize,
    /// Measured samples when its hyperparameters were last fitted.
    pub fitted_on: usize,
    /// The anchors it was fitted with: other anchors mean a refit.
    pub anchors: Vec<Sample>,
}

/// One trained version of a mission model, as the history lists it.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct VersionInfo {
    /// Version.
    pub version: u64,
    /// When it was trained (seconds since the Unix epoch; RFC 3339 in JSON).
    #[serde(serialize_with = "super::time::unix_as_rfc3339")]
    #[schema(value_type = String, format = DateTime)]
    pub trained_at: f64,
    /// Target samples it was trained on.
    pub trained_on: usize,
    /// The CV log-likelihood the search reached.
    pub objective: f64,
}

/// The current model of a mission's index, with how it came to be.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionModel {
    /// Mission.
    pub mission: MissionId,
    /// Index.
    pub index: Index,
    /// Version.
    pub version: u64,
    /// Target samples it was trained on.
    pub trained_on: usize,
    /// Each source's data version at training time: a restart retrains when
    /// a source changed meanwhile.
    pub source_versions: BTreeMap<String, u64>,
    /// The export with its training data, which rebuilds the model exactly.
    pub export: ModelExport,
    /// The versions trained, oldest first (the oldest are dropped past a
    /// limit).
    pub history: Vec<VersionInfo>,
}

//! The records the store keeps. They are plain data: the service decides
//! what they mean.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::engine::calibrated::LearningMethod;
use crate::engine::export::{GpExport, ModelExport};
use crate::samples::{Feature, Index, Sample};

/// A source domain of the library.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DomainRecord {
    /// Domain name (a safe key).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Artificial anchor samples (method.md §1), kept apart from measurements.
    #[serde(default)]
    pub anchors: Vec<Sample>,
    /// Where the data came from, e.g. the mission it was promoted from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<String>,
    /// Changes whenever the domain's anchors or samples change (a store-wide
    /// monotonic id, so a domain deleted and made again never reuses one).
    #[serde(default)]
    pub data_version: u64,
}

/// Per-index settings of a mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IndexSettings {
    /// lam_th.
    #[serde(default = "default_threshold")]
    pub lambda_threshold: f64,
    /// How the model is learned.
    #[serde(default = "default_learning")]
    pub learning: LearningMethod,
}

/// The learning method of a mission index when none is asked for.
pub fn default_learning() -> LearningMethod {
    crate::engine::calibrated::RECOMMENDED
}

fn default_threshold() -> f64 {
    0.8
}

impl Default for IndexSettings {
    fn default() -> Self {
        Self {
            lambda_threshold: default_threshold(),
            learning: default_learning(),
        }
    }
}

/// A mission: a target domain being driven, with its chosen sources.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionRecord {
    /// Identifier.
    pub id: String,
    /// Human name.
    pub name: String,
    /// Source domains.
    pub sources: Vec<String>,
    /// Modelled indices and their settings.
    pub indices: std::collections::BTreeMap<Index, IndexSettings>,
    /// Model inputs.
    pub features: Vec<Feature>,
    /// Seed of every search.
    pub seed: u64,
}

/// A domain's reference GPR for one index, fitted on one data version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceRecord {
    /// Domain.
    pub domain: String,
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
    #[serde(default)]
    pub samples_seen: usize,
    /// Measured samples when its hyperparameters were last fitted.
    #[serde(default)]
    pub fitted_on: usize,
    /// The anchors it was fitted with: other anchors mean a refit.
    #[serde(default)]
    pub anchors: Vec<Sample>,
}

/// One trained version of a mission model, as the history lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VersionInfo {
    /// Version.
    pub version: u64,
    /// When it was trained (seconds since the Unix epoch).
    pub trained_at: f64,
    /// Target samples it was trained on.
    pub trained_on: usize,
    /// The CV log-likelihood the search reached.
    pub objective: f64,
}

/// The current model of a mission's index, with how it came to be.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionModelRecord {
    /// Mission.
    pub mission: String,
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
    /// Every version so far, oldest first (bounded).
    pub history: Vec<VersionInfo>,
}

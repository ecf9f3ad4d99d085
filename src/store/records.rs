//! The records the store keeps, private to it: their serde is the on-disk
//! format (schema version in `migrations/`), separate from the domain types
//! the service works with and from any wire format. A change of these
//! shapes is a migration. Decoding a record parses it back into its domain
//! type, so a value the domain forbids never leaves the store.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::domain::{
    DomainName, IndexSettings, LambdaThreshold, Mission, MissionId, MissionModel, MissionName,
    ReferenceFit, SourceDomain, VersionInfo,
};
use crate::samples::{Feature, Index, Sample};
use travd_engine::learning::calibrated::LearningMethod;

use super::model_records::{GpRecord, ModelRecord};

/// A record type and the domain type it stores.
pub(super) trait Record: Serialize + serde::de::DeserializeOwned {
    /// The domain type.
    type Domain;
    /// The record of a domain value.
    fn of(value: &Self::Domain) -> Self;
    /// The domain value, or why this record does not make one.
    fn parse(self) -> Result<Self::Domain, String>;
}

fn reason(e: crate::domain::FieldError) -> String {
    e.to_string()
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct DomainRecord {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub anchors: Vec<Sample>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<String>,
    #[serde(default)]
    pub data_version: u64,
}

impl Record for DomainRecord {
    type Domain = SourceDomain;
    fn of(d: &SourceDomain) -> Self {
        Self {
            name: d.name.to_string(),
            description: d.description.clone(),
            anchors: d.anchors.clone(),
            provenance: d.provenance.clone(),
            data_version: d.data_version,
        }
    }
    fn parse(self) -> Result<SourceDomain, String> {
        let name = DomainName::parse("name", &self.name).map_err(reason)?;
        let anchors = crate::domain::parse_anchors(name.as_str(), self.anchors).map_err(reason)?;
        Ok(SourceDomain {
            name,
            description: self.description,
            anchors,
            provenance: self.provenance,
            data_version: self.data_version,
        })
    }
}

/// Records of schema 1 may lack either field; they read as the defaults
/// they were written under.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct IndexSettingsRecord {
    #[serde(default = "default_threshold")]
    lambda_threshold: f64,
    #[serde(default = "default_learning")]
    learning: LearningMethod,
}

fn default_threshold() -> f64 {
    crate::domain::mission::DEFAULT_LAMBDA_THRESHOLD
}

/// What a record without a method was written under: `marginal`, the
/// default until `marginal_open` replaced it (a record read back keeps its
/// method, whatever today's default).
fn default_learning() -> LearningMethod {
    LearningMethod::Marginal
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct MissionRecord {
    pub id: String,
    name: String,
    sources: Vec<String>,
    /// Records written before it: their sources were used as named.
    #[serde(default)]
    default_sources: bool,
    indices: BTreeMap<Index, IndexSettingsRecord>,
    features: Vec<Feature>,
    seed: u64,
}

impl Record for MissionRecord {
    type Domain = Mission;
    fn of(m: &Mission) -> Self {
        Self {
            id: m.id.to_string(),
            name: m.name.to_string(),
            sources: m.sources.iter().map(ToString::to_string).collect(),
            default_sources: m.default_sources,
            indices: m
                .indices
                .iter()
                .map(|(i, s)| {
                    let record = IndexSettingsRecord {
                        lambda_threshold: s.lambda_threshold.get(),
                        learning: s.learning,
                    };
                    (*i, record)
                })
                .collect(),
            features: m.features.clone(),
            seed: m.seed,
        }
    }
    fn parse(self) -> Result<Mission, String> {
        let sources = self
            .sources
            .iter()
            .map(|s| DomainName::parse("sources", s))
            .collect::<Result<_, _>>()
            .map_err(reason)?;
        let indices = self
            .indices
            .into_iter()
            .map(|(i, s)| {
                let threshold = LambdaThreshold::parse("lambda_threshold", s.lambda_threshold)?;
                let settings = IndexSettings {
                    lambda_threshold: threshold,
                    learning: s.learning,
                };
                Ok((i, settings))
            })
            .collect::<Result<BTreeMap<_, _>, _>>()
            .map_err(reason)?;
        if indices.is_empty() {
            return Err("a mission without indices".into());
        }
        Ok(Mission {
            id: MissionId::parse("id", &self.id).map_err(reason)?,
            name: MissionName::parse("name", &self.name).map_err(reason)?,
            sources,
            default_sources: self.default_sources,
            indices,
            features: self.features,
            seed: self.seed,
        })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct ReferenceRecord {
    domain: String,
    index: Index,
    data_version: u64,
    fitted_at: f64,
    model: GpRecord,
    #[serde(default)]
    samples_seen: usize,
    #[serde(default)]
    fitted_on: usize,
    #[serde(default)]
    anchors: Vec<Sample>,
}

impl Record for ReferenceRecord {
    type Domain = ReferenceFit;
    fn of(r: &ReferenceFit) -> Self {
        Self {
            domain: r.domain.to_string(),
            index: r.index,
            data_version: r.data_version,
            fitted_at: r.fitted_at,
            model: (&r.model).into(),
            samples_seen: r.samples_seen,
            fitted_on: r.fitted_on,
            anchors: r.anchors.clone(),
        }
    }
    fn parse(self) -> Result<ReferenceFit, String> {
        Ok(ReferenceFit {
            domain: DomainName::parse("domain", &self.domain).map_err(reason)?,
            index: self.index,
            data_version: self.data_version,
            fitted_at: self.fitted_at,
            model: self.model.into(),
            samples_seen: self.samples_seen,
            fitted_on: self.fitted_on,
            anchors: self.anchors,
        })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct VersionRecord {
    version: u64,
    trained_at: f64,
    trained_on: usize,
    objective: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct MissionModelRecord {
    mission: String,
    index: Index,
    version: u64,
    trained_on: usize,
    source_versions: BTreeMap<String, u64>,
    export: ModelRecord,
    history: Vec<VersionRecord>,
}

impl Record for MissionModelRecord {
    type Domain = MissionModel;
    fn of(m: &MissionModel) -> Self {
        Self {
            mission: m.mission.to_string(),
            index: m.index,
            version: m.version,
            trained_on: m.trained_on,
            source_versions: m.source_versions.clone(),
            export: (&m.export).into(),
            history: m
                .history
                .iter()
                .map(|h| VersionRecord {
                    version: h.version,
                    trained_at: h.trained_at,
                    trained_on: h.trained_on,
                    objective: h.objective,
                })
                .collect(),
        }
    }
    fn parse(self) -> Result<MissionModel, String> {
        Ok(MissionModel {
            mission: MissionId::parse("mission", &self.mission).map_err(reason)?,
            index: self.index,
            version: self.version,
            trained_on: self.trained_on,
            source_versions: self.source_versions,
            export: self.export.into(),
            history: self
                .history
                .into_iter()
                .map(|h| VersionInfo {
                    version: h.version,
                    trained_at: h.trained_at,
                    trained_on: h.trained_on,
                    objective: h.objective,
                })
                .collect(),
        })
    }
}

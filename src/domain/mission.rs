//! A mission and what creating one takes: the wire's loose values parsed
//! into settings that cannot be out of range, with every default declared
//! here once.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::samples::{Feature, Index};
use travd_engine::learning::calibrated::{LearningMethod, RECOMMENDED};

use super::field::FieldError;
use super::names::{DomainName, MissionId, MissionName};

/// lam_th when none is asked for (method.md §4).
pub const DEFAULT_LAMBDA_THRESHOLD: f64 = 0.8;
/// The features a mission models when none are asked for.
pub const DEFAULT_FEATURES: [Feature; 1] = [Feature::PitchDeg];
/// The features a mission may model, in the order its inputs take them:
/// pitch always, then roll and roughness if asked for.
pub const SUPPORTED_FEATURES: [Feature; 3] =
    [Feature::PitchDeg, Feature::RollDeg, Feature::RoughnessM];
/// The largest seed: 2^53 - 1, the largest whole number every JSON client
/// (JavaScript's among them) reads exactly.
pub const MAX_SEED: u64 = (1 << 53) - 1;
/// The indices a mission models when none are asked for.
pub const DEFAULT_INDICES: [Index; 2] = [Index::Slip, Index::Power];

/// lam_th: a similarity threshold, finite and in [-1, 1] (method.md §4:
/// lam is a correlation-like weight in [-1, 1]).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize)]
#[serde(transparent)]
pub struct LambdaThreshold(f64);

impl utoipa::PartialSchema for LambdaThreshold {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        utoipa::openapi::ObjectBuilder::new()
            .schema_type(utoipa::openapi::Type::Number)
            .minimum(Some(-1.0))
            .maximum(Some(1.0))
            .description(Some(
                "lam_th: sources (or lambda values) below it are left out (method.md §4)",
            ))
            .into()
    }
}

impl utoipa::ToSchema for LambdaThreshold {}

impl LambdaThreshold {
    /// Parses a threshold.
    pub fn parse(field: &str, v: f64) -> Result<Self, FieldError> {
        if v.is_finite() && (-1.0..=1.0).contains(&v) {
            Ok(Self(v))
        } else {
            Err(FieldError::new(
                field,
                format!("must be a finite number in [-1, 1], got {v}"),
            ))
        }
    }

    /// The threshold.
    pub fn get(self) -> f64 {
        self.0
    }
}

impl Default for LambdaThreshold {
    fn default() -> Self {
        Self(DEFAULT_LAMBDA_THRESHOLD)
    }
}

/// How one index of a mission is learned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct IndexSettings {
    /// lam_th.
    pub lambda_threshold: LambdaThreshold,
    /// The learning method.
    #[schema(value_type = super::learning_method::LearningMethodName)]
    pub learning: LearningMethod,
}

impl Default for IndexSettings {
    fn default() -> Self {
        Self {
            lambda_threshold: LambdaThreshold::default(),
            learning: RECOMMENDED,
        }
    }
}

/// The settings of one index that a request gives; the others stay.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IndexChange {
    /// lam_th, when given.
    pub lambda_threshold: Option<LambdaThreshold>,
    /// The learning method, when given.
    pub learning: Option<LearningMethod>,
}

impl IndexChange {
    /// `settings` with what this change gives.
    pub fn applied_to(self, settings: IndexSettings) -> IndexSettings {
        IndexSettings {
            lambda_threshold: self.lambda_threshold.unwrap_or(settings.lambda_threshold),
            learning: self.learning.unwrap_or(settings.learning),
        }
    }
}

/// A mission: a target domain being driven, with its chosen sources.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Mission {
    /// Identifier.
    pub id: MissionId,
    /// Human name.
    pub name: MissionName,
    /// Source domains, each once.
    pub sources: Vec<DomainName>,
    /// Whether `sources` is the library's default (every domain at
    /// creation) rather than a list the client named: then, per index, a
    /// source without samples of that index is left out of its model
    /// instead of stopping it.
    pub default_sources: bool,
    /// Modelled indices and their settings (at least one).
    pub indices: BTreeMap<Index, IndexSettings>,
    /// Model inputs.
    pub features: Vec<Feature>,
    /// Seed of every search.
    pub seed: u64,
}

impl Mission {
    /// Whether `domain` is one of the mission's sources.
    pub fn uses(&self, domain: &str) -> bool {
        self.sources.iter().any(|s| s == domain)
    }
}

/// One index's settings as a transport received them, unparsed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IndexDraft {
    /// Index name.
    pub index: String,
    /// lam_th, when given.
    pub lambda_threshold: Option<f64>,
    /// Learning method name, when given.
    pub learning: Option<String>,
}

/// A mission as a transport received it, unparsed: both transports build
/// one, so both refuse the same values with the same message.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MissionDraft {
    /// Human name.
    pub name: String,
    /// Source domain names; `None`: every domain of the library.
    pub sources: Option<Vec<String>>,
    /// Per-index settings; `None`: [`DEFAULT_INDICES`] with the defaults.
    pub indices: Option<Vec<IndexDraft>>,
    /// Feature names; `None`: [`DEFAULT_FEATURES`].
    pub features: Option<Vec<String>>,
    /// Seed; `None`: 0.
    pub seed: Option<u64>,
}

/// A parsed request for a new mission.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionSpec {
    /// Human name.
    pub name: MissionName,
    /// Sources, each once; `None`: every domain at creation.
    pub sources: Option<Vec<DomainName>>,
    /// Indices and settings.
    pub indices: BTreeMap<Index, IndexSettings>,
    /// Features.
    pub features: Vec<Feature>,
    /// Seed.
    pub seed: u64,
}

impl MissionSpec {
    /// Parses a draft, naming the first field that is wrong.
    pub fn parse(draft: MissionDraft) -> Result<Self, FieldError> {
        Ok(Self {
            name: MissionName::parse("name", &draft.name)?,
            sources: draft.sources.map(|s| parse_sources(&s)).transpose()?,
            indices: match draft.indices {
                None => DEFAULT_INDICES
                    .into_iter()
                    .map(|i| (i, IndexSettings::default()))
                    .collect(),
                Some(list) => parse_indices(list)?,
            },
            features: match draft.features {
                None => DEFAULT_FEATURES.to_vec(),
                Some(names) => parse_features(&names)?,
            },
            seed: match draft.seed {
                None => 0,
                Some(seed) if seed <= MAX_SEED => seed,
                Some(seed) => {
                    return Err(FieldError::new(
                        "seed",
                        format!("must be at most {MAX_SEED} (2^53 - 1), got {seed}"),
                    ));
                }
            },
        })
    }
}

pub(super) fn parse_sources(names: &[String]) -> Result<Vec<DomainName>, FieldError> {
    if names.is_empty() {
        return Err(FieldError::new(
            "sources",
            "is empty: a mission needs at least one source domain (leave it out for every domain)",
        ));
    }
    let mut out: Vec<DomainName> = Vec::with_capacity(names.len());
    for (i, name) in names.iter().enumerate() {
        let name = DomainName::parse(&format!("sources[{i}]"), name)?;
        if out.contains(&name) {
            return Err(FieldError::new(
                format!("sources[{i}]"),
                format!("{:?} is listed twice", name.as_str()),
            ));
        }
        out.push(name);
    }
    Ok(out)
}

fn parse_indices(list: Vec<IndexDraft>) -> Result<BTreeMap<Index, IndexSettings>, FieldError> {
    if list.is_empty() {
        return Err(FieldError::new(
            "indices",
            "is empty: a mission needs at least one index (leave it out for slip and power)",
        ));
    }
    Ok(parse_index_changes(list)?
        .into_iter()
        .map(|(index, change)| (index, change.applied_to(IndexSettings::default())))
        .collect())
}

/// Each index's settings as given, naming the first field that is wrong
/// (an unknown index, an index given twice, a value out of range).
pub(super) fn parse_index_changes(
    list: Vec<IndexDraft>,
) -> Result<BTreeMap<Index, IndexChange>, FieldError> {
    let mut out = BTreeMap::new();
    for draft in list {
        let index = Index::parse(&draft.index).map_err(|_| {
            FieldError::new(
                format!("indices.{}", draft.index),
                "is not an index (known: slip, power)",
            )
        })?;
        let field = format!("indices.{}", index.name());
        let change = IndexChange {
            lambda_threshold: draft
                .lambda_threshold
                .map(|v| LambdaThreshold::parse(&format!("{field}.lambda_threshold"), v))
                .transpose()?,
            learning: draft
                .learning
                .as_deref()
                .map(|name| parse_learning(&format!("{field}.learning"), name))
                .transpose()?,
        };
        if out.insert(index, change).is_some() {
            return Err(FieldError::new(field, "is given twice"));
        }
    }
    Ok(out)
}

/// Parses a learning method's name.
pub fn parse_learning(field: &str, name: &str) -> Result<LearningMethod, FieldError> {
    LearningMethod::parse(name).ok_or_else(|| {
        let known: Vec<&str> = LearningMethod::ALL.iter().map(|m| m.name()).collect();
        FieldError::new(
            field,
            format!(
                "{name:?} is not a learning method (known: {})",
                known.join(", ")
            ),
        )
    })
}

fn parse_features(names: &[String]) -> Result<Vec<Feature>, FieldError> {
    let mut out = Vec::with_capacity(names.len());
    for (i, name) in names.iter().enumerate() {
        let field = format!("features[{i}]");
        let feature = Feature::parse(name).map_err(|e| FieldError::new(&field, e.to_string()))?;
        if out.contains(&feature) {
            return Err(FieldError::new(field, format!("{name:?} is listed twice")));
        }
        out.push(feature);
    }
    // Pitch is what every source and every query has; the inputs keep
    // one order so a query point's coordinates mean the same everywhere.
    let ordered: Vec<Feature> = SUPPORTED_FEATURES
        .iter()
        .copied()
        .filter(|f| out.contains(f))
        .collect();
    if out.first() != Some(&Feature::PitchDeg) || out != ordered {
        let names: Vec<&str> = SUPPORTED_FEATURES.iter().map(|f| f.name()).collect();
        return Err(FieldError::new(
            "features",
            format!(
                "pitch_deg first, then any of the others in the order [{}]",
                names.join(", ")
            ),
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draft() -> MissionDraft {
        MissionDraft {
            name: "dune".into(),
            ..MissionDraft::default()
        }
    }

    #[test]
    fn defaults_are_slip_and_power_at_lam_th_08_with_pitch() {
        let spec = MissionSpec::parse(draft()).unwrap();
        assert_eq!(spec.indices.len(), 2);
        assert_eq!(spec.indices[&Index::Slip].lambda_threshold.get(), 0.8);
        assert_eq!(spec.indices[&Index::Power].learning, RECOMMENDED);
        assert_eq!(spec.features, [Feature::PitchDeg]);
        assert_eq!(spec.sources, None);
    }

    fn with_indices(list: Vec<IndexDraft>) -> MissionDraft {
        MissionDraft {
            indices: Some(list),
            ..draft()
        }
    }

    fn with_sources(names: &[&str]) -> MissionDraft {
        MissionDraft {
            sources: Some(names.iter().map(|s| s.to_string()).collect()),
            ..draft()
        }
    }

    fn index(name: &str, lambda: Option<f64>) -> IndexDraft {
        IndexDraft {
            index: name.into(),
            lambda_threshold: lambda,
            learning: None,
        }
    }

    fn field_of(d: MissionDraft) -> String {
        MissionSpec::parse(d).unwrap_err().field
    }

    #[test]
    fn each_bad_value_names_its_field() {
        let threshold = "indices.slip.lambda_threshold";
        for v in [f64::NEG_INFINITY, f64::INFINITY, f64::NAN, -5.0, 1.0001] {
            assert_eq!(
                field_of(with_indices(vec![index("slip", Some(v))])),
                threshold,
                "{v}"
            );
        }
        let twice = vec![index("slip", Some(0.3)), index("slip", Some(0.4))];
        assert_eq!(field_of(with_indices(twice)), "indices.slip");
        assert_eq!(
            field_of(with_indices(vec![index("slop", None)])),
            "indices.slop"
        );
        assert_eq!(field_of(with_indices(vec![])), "indices");
        assert_eq!(field_of(with_sources(&[])), "sources");
        assert_eq!(field_of(with_sources(&["gravel", "gravel"])), "sources[1]");
        assert_eq!(field_of(with_sources(&[".."])), "sources[0]");
        let blank = MissionDraft {
            name: " ".into(),
            ..draft()
        };
        assert_eq!(field_of(blank), "name");
        let tilt = MissionDraft {
            features: Some(vec!["pitch_deg".into(), "tilt".into()]),
            ..draft()
        };
        assert_eq!(field_of(tilt), "features[1]");
        let with = |names: &[&str]| MissionDraft {
            features: Some(names.iter().map(|n| n.to_string()).collect()),
            ..draft()
        };
        assert_eq!(field_of(with(&["roll_deg"])), "features");
        assert_eq!(
            field_of(with(&["pitch_deg", "roughness_m", "roll_deg"])),
            "features"
        );
        assert_eq!(field_of(with(&["pitch_deg", "pitch_deg"])), "features[1]");
        for ok in [
            vec!["pitch_deg", "roll_deg"],
            vec!["pitch_deg", "roughness_m"],
            vec!["pitch_deg", "roll_deg", "roughness_m"],
        ] {
            let spec = MissionSpec::parse(with(&ok)).expect("parses");
            assert_eq!(
                spec.features.iter().map(|f| f.name()).collect::<Vec<_>>(),
                ok
            );
        }
        let lowest = MissionSpec::parse(with_indices(vec![index("slip", Some(-1.0))])).unwrap();
        assert_eq!(lowest.indices[&Index::Slip].lambda_threshold.get(), -1.0);
    }
}

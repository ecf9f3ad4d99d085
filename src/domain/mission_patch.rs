//! A change to a mission as a transport received it and as the service
//! applies it: its name, its sources, and the settings of the indices it
//! models. What is left out stays as it is.

use std::collections::BTreeMap;

use crate::samples::Index;

use super::field::FieldError;
use super::mission::{IndexChange, IndexDraft, parse_index_changes, parse_sources};
use super::names::{DomainName, MissionName};

/// Which sources a mission is to have.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceChoice {
    /// Every domain of the library at the time of the change, each index's
    /// model leaving out a domain without its samples.
    Library,
    /// These, each once.
    Named(Vec<DomainName>),
}

/// A mission change as a transport received it, unparsed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MissionPatchDraft {
    /// New name, when given.
    pub name: Option<String>,
    /// New sources, when given: `Some(None)` for the library's default.
    pub sources: Option<Option<Vec<String>>>,
    /// Settings of modelled indices, when given (then not empty); only
    /// the fields given change.
    pub indices: Option<Vec<IndexDraft>>,
}

/// A parsed mission change.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MissionPatch {
    /// New name.
    pub name: Option<MissionName>,
    /// New sources.
    pub sources: Option<SourceChoice>,
    /// Per index, the settings that change.
    pub indices: BTreeMap<Index, IndexChange>,
}

impl MissionPatch {
    /// Parses a draft, naming the first field that is wrong.
    pub fn parse(draft: MissionPatchDraft) -> Result<Self, FieldError> {
        Ok(Self {
            name: draft
                .name
                .map(|n| MissionName::parse("name", &n))
                .transpose()?,
            sources: draft
                .sources
                .map(|choice| match choice {
                    None => Ok(SourceChoice::Library),
                    Some(names) => parse_sources(&names).map(SourceChoice::Named),
                })
                .transpose()?,
            indices: match draft.indices {
                None => BTreeMap::new(),
                Some(list) if list.is_empty() => {
                    return Err(FieldError::new(
                        "indices",
                        "is empty: name an index to change, or leave it out",
                    ));
                }
                Some(list) => parse_index_changes(list)?,
            },
        })
    }

    /// Whether the change could change what a model learns (its sources
    /// or settings), so that the mission's models are retrained.
    pub fn retrains(&self) -> bool {
        self.sources.is_some() || !self.indices.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::IndexSettings;

    fn field_of(draft: MissionPatchDraft) -> String {
        MissionPatch::parse(draft).unwrap_err().field
    }

    #[test]
    fn a_change_names_its_bad_field_and_keeps_what_it_leaves_out() {
        let slip = |lambda: Option<f64>, learning: Option<&str>| IndexDraft {
            index: "slip".into(),
            lambda_threshold: lambda,
            learning: learning.map(Into::into),
        };
        let with_indices = |indices| MissionPatchDraft {
            indices: Some(indices),
            ..Default::default()
        };
        assert_eq!(
            field_of(with_indices(vec![slip(Some(1.5), None)])),
            "indices.slip.lambda_threshold"
        );
        assert_eq!(
            field_of(with_indices(vec![slip(None, Some("magic"))])),
            "indices.slip.learning"
        );
        assert_eq!(
            field_of(with_indices(vec![slip(None, None), slip(None, None)])),
            "indices.slip"
        );
        let name = MissionPatchDraft {
            name: Some("  ".into()),
            ..Default::default()
        };
        assert_eq!(field_of(name), "name");
        assert_eq!(field_of(with_indices(vec![])), "indices");
        let sources = |names: &[&str]| MissionPatchDraft {
            sources: Some(Some(names.iter().map(|n| n.to_string()).collect())),
            ..Default::default()
        };
        assert_eq!(field_of(sources(&[])), "sources");
        assert_eq!(field_of(sources(&["a", "a"])), "sources[1]");
        let library = MissionPatchDraft {
            sources: Some(None),
            ..Default::default()
        };
        let patch = MissionPatch::parse(library).unwrap();
        assert_eq!(patch.sources, Some(SourceChoice::Library));
        assert!(patch.retrains());
        assert!(
            !MissionPatch::parse(MissionPatchDraft::default())
                .unwrap()
                .retrains()
        );
        let change = MissionPatch::parse(with_indices(vec![slip(Some(0.5), None)])).unwrap();
        let settings = change.indices[&Index::Slip].applied_to(IndexSettings::default());
        assert_eq!(settings.lambda_threshold.get(), 0.5);
        assert_eq!(settings.learning, IndexSettings::default().learning);
    }
}

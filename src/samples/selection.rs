//! Turning samples into an engine training set for one index: which rows,
//! which features, and which are anchors.

use travd_engine::base::data::Dataset;
use travd_engine::learning::reference::Anchor;

use super::{Feature, Index, Sample, SampleError};

/// Which samples of a domain go into a training set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    /// Keep only samples with pitch strictly below this (degrees).
    pub max_pitch_exclusive: Option<f64>,
    /// Keep only samples with pitch at or above this (degrees).
    pub min_pitch_inclusive: Option<f64>,
}

impl Selection {
    /// Every sample.
    pub fn all() -> Self {
        Self {
            max_pitch_exclusive: None,
            min_pitch_inclusive: None,
        }
    }

    fn keeps(&self, s: &Sample) -> bool {
        self.max_pitch_exclusive.is_none_or(|m| s.pitch_deg < m)
            && self.min_pitch_inclusive.is_none_or(|m| s.pitch_deg >= m)
    }
}

/// The domain's measured samples and anchors for `index`, in file order.
pub struct DomainData {
    /// Measured samples as a data set.
    pub measured: Dataset,
    /// Anchor rows of the domain for this index.
    pub anchors: Vec<Anchor>,
}

fn features_of(s: &Sample, features: &[Feature]) -> Result<Vec<f64>, SampleError> {
    features
        .iter()
        .map(|&f| {
            s.feature(f).ok_or_else(|| {
                SampleError::Invalid(format!(
                    "a {} sample at pitch {} lacks feature {}",
                    s.domain,
                    s.pitch_deg,
                    f.name()
                ))
            })
        })
        .collect()
}

/// Selects `domain`'s samples that carry `index`, split into measured ones
/// (filtered by `selection`) and anchors (never filtered: they are the
/// domain's own prior knowledge).
pub fn domain_data(
    samples: &[Sample],
    domain: &str,
    index: Index,
    features: &[Feature],
    selection: Selection,
) -> Result<DomainData, SampleError> {
    let mut rows = Vec::new();
    let mut y = Vec::new();
    let mut anchors = Vec::new();
    for s in samples.iter().filter(|s| s.domain == domain) {
        let Some(v) = s.value(index) else { continue };
        let x = features_of(s, features)?;
        if s.anchor {
            anchors.push(Anchor { x, y: v });
        } else if selection.keeps(s) {
            rows.push(x);
            y.push(v);
        }
    }
    if rows.is_empty() {
        return Err(SampleError::NoSamples(format!(
            "domain {domain:?} has no measured {} samples in the selection",
            index.name()
        )));
    }
    Ok(DomainData {
        measured: Dataset::new(&rows, &y)?,
        anchors,
    })
}

/// Domain names in order of first appearance.
pub fn domains(samples: &[Sample]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for s in samples {
        if !out.contains(&s.domain) {
            out.push(s.domain.clone());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples::csv::parse_samples;

    #[test]
    fn selects_by_domain_index_and_slope() {
        let text = "domain,pitch_deg,slip,power_w,anchor\n\
                    a,1,0.1,10,0\na,4,0.2,12,0\na,6,0.4,15,0\nb,2,0.3,11,0\na,0,0,,1\na,30,1,,1\n";
        let s = parse_samples(text).unwrap();
        let d = domain_data(
            &s,
            "a",
            Index::Slip,
            &[Feature::PitchDeg],
            Selection {
                max_pitch_exclusive: Some(5.0),
                min_pitch_inclusive: None,
            },
        )
        .unwrap();
        assert_eq!(d.measured.y(), &[0.1, 0.2]);
        assert_eq!(d.anchors.len(), 2);
        let p = domain_data(
            &s,
            "a",
            Index::Power,
            &[Feature::PitchDeg],
            Selection::all(),
        )
        .unwrap();
        assert_eq!(p.measured.y(), &[10.0, 12.0, 15.0]);
        assert!(p.anchors.is_empty());
        assert!(domain_data(&s, "c", Index::Slip, &[Feature::PitchDeg], Selection::all()).is_err());
        assert!(domain_data(&s, "a", Index::Slip, &[Feature::RollDeg], Selection::all()).is_err());
        assert_eq!(domains(&s), vec!["a", "b"]);
    }
}

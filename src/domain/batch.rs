//! Samples as they enter travd: a batch for one owner, every sample checked
//! field by field, labelled and with its time normalised, or none of it.

use thiserror::Error;

use crate::samples::Sample;

use super::field::FieldError;
use super::idempotency::{BatchKey, Receipt};
use super::names::DomainName;
use super::time::SampleTime;

/// Most samples one ingest batch may carry.
pub const MAX_BATCH: usize = 100_000;
/// Longest rover name a sample may carry.
pub const MAX_ROVER_LEN: usize = 200;

/// Whose samples a batch is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Owner<'a> {
    /// A source domain: rows may name it, never another.
    Domain(&'a str),
    /// A mission: rows keep the surface label the rover gave, if any.
    Mission(&'a str),
}

/// Why a batch was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BatchError {
    /// More samples than one batch takes.
    #[error("{0} samples in one batch; at most {MAX_BATCH}: split it")]
    TooLarge(usize),
    /// A sample (or the batch) is wrong.
    #[error(transparent)]
    Field(#[from] FieldError),
}

/// A non-empty batch of measured samples, each valid, labelled with its
/// surface and with its time in the one normalised form.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    samples: Vec<Sample>,
    key: Option<BatchKey>,
}

impl Batch {
    /// Parses `samples` for `owner`, naming the first bad field
    /// (`samples[3].time`).
    pub fn parse(owner: Owner<'_>, samples: Vec<Sample>) -> Result<Self, BatchError> {
        if samples.is_empty() {
            return Err(FieldError::new("samples", "the batch holds no samples").into());
        }
        if samples.len() > MAX_BATCH {
            return Err(BatchError::TooLarge(samples.len()));
        }
        let samples = samples
            .into_iter()
            .enumerate()
            .map(|(i, s)| measured(owner, s).map_err(|e| e.within(&format!("samples[{i}]"))))
            .collect::<Result<_, _>>()?;
        Ok(Self { samples, key: None })
    }

    /// The batch under the client's key: a retry under it is stored once.
    #[must_use]
    pub fn with_key(self, key: Option<BatchKey>) -> Self {
        Self { key, ..self }
    }

    /// What the store keeps to recognise a retry, if the batch has a key.
    pub fn receipt(&self) -> Option<Receipt> {
        self.key.clone().map(|key| Receipt::of(key, &self.samples))
    }

    /// The samples.
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    /// How many.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Never true: a batch holds at least one sample.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The samples, owned.
    pub fn into_samples(self) -> Vec<Sample> {
        self.samples
    }
}

fn measured(owner: Owner<'_>, mut s: Sample) -> Result<Sample, FieldError> {
    if s.anchor {
        return Err(FieldError::new(
            "anchor",
            "is true; set anchors with the domain (PUT /v1/domains/{name})",
        ));
    }
    match owner {
        Owner::Domain(name) if !s.domain.is_empty() && s.domain != name => {
            return Err(FieldError::new(
                "domain",
                format!("says {:?}, posted to domain {name:?}", s.domain),
            ));
        }
        Owner::Domain(name) | Owner::Mission(name) if s.domain.is_empty() => {
            s.domain = name.to_string();
        }
        _ => {}
    }
    check_values(&mut s)?;
    Ok(s)
}

/// Parses anchors for `domain`: artificial points (method.md §1) with the
/// same checks as measurements, named `anchors[i]`.
pub fn parse_anchors(domain: &str, anchors: Vec<Sample>) -> Result<Vec<Sample>, FieldError> {
    anchors
        .into_iter()
        .enumerate()
        .map(|(i, mut a)| {
            a.domain = domain.to_string();
            a.anchor = true;
            check_values(&mut a).map_err(|e| e.within(&format!("anchors[{i}]")))?;
            Ok(a)
        })
        .collect()
}

/// The sample's values ([`Sample::value_error`]), a label that is a valid
/// name, a sane rover name and a real time (normalised in place).
fn check_values(s: &mut Sample) -> Result<(), FieldError> {
    if let Some((field, reason)) = s.value_error() {
        return Err(FieldError::new(field, reason));
    }
    DomainName::parse("domain", &s.domain)?;
    if let Some(rover) = &s.rover
        && (rover.chars().count() > MAX_ROVER_LEN || rover.chars().any(char::is_control))
    {
        return Err(FieldError::new(
            "rover",
            format!("must be at most {MAX_ROVER_LEN} characters without control characters"),
        ));
    }
    if let Some(time) = &s.time {
        s.time = Some(SampleTime::parse("time", time)?.as_str().to_string());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(domain: &str, pitch: f64) -> Sample {
        Sample {
            slip: Some(0.1),
            ..Sample::at(domain, pitch)
        }
    }

    #[test]
    fn labels_are_filled_times_normalised_and_the_first_bad_field_named() {
        let ok = Batch::parse(Owner::Domain("gravel"), vec![sample("", 3.0)]).unwrap();
        assert_eq!(ok.samples()[0].domain, "gravel");
        let e = Batch::parse(
            Owner::Domain("gravel"),
            vec![sample("", 3.0), sample("sand", 2.0)],
        )
        .unwrap_err();
        assert_eq!(
            e,
            BatchError::Field(FieldError::new(
                "samples[1].domain",
                "says \"sand\", posted to domain \"gravel\""
            ))
        );
        let mission = Batch::parse(Owner::Mission("m1"), vec![sample("sand", 2.0)]).unwrap();
        assert_eq!(
            mission.samples()[0].domain,
            "sand",
            "a rover's own surface label is kept"
        );
        let timed = Sample {
            time: Some("1797400642".into()),
            ..sample("", 1.0)
        };
        let batch = Batch::parse(Owner::Mission("m1"), vec![timed]).unwrap();
        assert_eq!(
            batch.samples()[0].time.as_deref(),
            Some("2026-12-16T05:57:22Z")
        );
        let cases = [
            (sample("", f64::NAN), "samples[0].pitch_deg"),
            (sample("", 91.0), "samples[0].pitch_deg"),
            (
                Sample {
                    slip: None,
                    ..sample("", 1.0)
                },
                "samples[0].slip",
            ),
            (
                Sample {
                    time: Some("noon".into()),
                    ..sample("", 1.0)
                },
                "samples[0].time",
            ),
            (
                Sample {
                    anchor: true,
                    ..sample("", 1.0)
                },
                "samples[0].anchor",
            ),
            (sample("..", 1.0), "samples[0].domain"),
        ];
        for (s, field) in cases {
            match Batch::parse(Owner::Mission("m1"), vec![s]) {
                Err(BatchError::Field(e)) => assert_eq!(e.field, field, "{e}"),
                other => panic!("{field}: {other:?}"),
            }
        }
        assert!(matches!(
            Batch::parse(Owner::Mission("m1"), vec![]),
            Err(BatchError::Field(e)) if e.field == "samples"
        ));
    }
}

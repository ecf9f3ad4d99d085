//! Checking an ingest batch before anything of it is stored.

use crate::samples::Sample;

use super::error::ServiceError;

/// Most samples one ingest batch may carry.
pub const MAX_BATCH: usize = 100_000;

/// Whose samples a batch is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Owner<'a> {
    /// A source domain: rows may name it, never another.
    Domain(&'a str),
    /// A mission: rows keep the surface label the rover gave, if any.
    Mission(&'a str),
}

/// Validates a batch for `owner`: sets missing domain labels, refuses
/// anchors (they are set with the domain) and invalid samples, naming the
/// first bad row.
pub fn normalise_batch(
    owner: Owner<'_>,
    samples: Vec<Sample>,
) -> Result<Vec<Sample>, ServiceError> {
    if samples.is_empty() {
        return Err(ServiceError::Invalid("the batch holds no samples".into()));
    }
    if samples.len() > MAX_BATCH {
        return Err(ServiceError::TooLarge(format!(
            "{} samples in one batch; at most {MAX_BATCH}: split it",
            samples.len()
        )));
    }
    let label = match owner {
        Owner::Domain(name) | Owner::Mission(name) => name,
    };
    samples
        .into_iter()
        .enumerate()
        .map(|(i, mut s)| {
            if s.anchor {
                return Err(ServiceError::Invalid(format!(
                    "sample {i} is an anchor; set anchors with the domain"
                )));
            }
            if let Owner::Domain(name) = owner
                && !s.domain.is_empty()
                && s.domain != name
            {
                return Err(ServiceError::Invalid(format!(
                    "sample {i} says domain {:?}, posted to {name:?}",
                    s.domain
                )));
            }
            if s.domain.is_empty() {
                s.domain = label.to_string();
            }
            s.validate()
                .map_err(|e| ServiceError::Invalid(format!("sample {i}: {e}")))?;
            Ok(s)
        })
        .collect()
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
    fn labels_are_filled_and_the_first_bad_row_is_named() {
        let ok = normalise_batch(Owner::Domain("gravel"), vec![sample("", 3.0)]).unwrap();
        assert_eq!(ok[0].domain, "gravel");
        let e = normalise_batch(
            Owner::Domain("gravel"),
            vec![sample("", 3.0), sample("sand", 2.0)],
        )
        .unwrap_err();
        assert!(e.to_string().contains("sample 1"), "{e}");
        let mission = normalise_batch(Owner::Mission("m1"), vec![sample("sand", 2.0)]).unwrap();
        assert_eq!(
            mission[0].domain, "sand",
            "a rover's own surface label is kept"
        );
        let e = normalise_batch(Owner::Mission("m1"), vec![sample("", f64::NAN)]).unwrap_err();
        assert!(e.to_string().contains("sample 0"), "{e}");
        assert!(matches!(
            normalise_batch(Owner::Mission("m1"), vec![]),
            Err(ServiceError::Invalid(_))
        ));
    }
}

//! Split rules shared by the evaluations: which rows train, which test.

use crate::samples::selection::{Selection, domain_data, domains};
use crate::samples::{Feature, Index, Sample};
use travd_engine::base::data::Dataset;

use super::EvaluationError;

/// A target domain split by slope (method.md §7): measured rows below the
/// maximum training slope train, the rest test. Anchors are in neither:
/// they are prior knowledge of a *source*, never evidence about a target.
#[derive(Debug, Clone)]
pub struct SlopeSplit {
    /// Rows with pitch < max slope.
    pub train: Dataset,
    /// Rows with pitch >= max slope.
    pub test: Dataset,
}

/// Splits `domain`'s measured `index` samples at `max_train_deg`, pitch
/// the only feature (the paper's evaluations).
pub fn slope_split(
    samples: &[Sample],
    domain: &str,
    index: Index,
    max_train_deg: f64,
) -> Result<SlopeSplit, EvaluationError> {
    slope_split_on(samples, domain, index, max_train_deg, &[Feature::PitchDeg])
}

/// [`slope_split`] with `features` as the inputs (pitch first).
pub fn slope_split_on(
    samples: &[Sample],
    domain: &str,
    index: Index,
    max_train_deg: f64,
    features: &[Feature],
) -> Result<SlopeSplit, EvaluationError> {
    require_domain(samples, domain)?;
    let below = Selection {
        max_pitch_exclusive: Some(max_train_deg),
        min_pitch_inclusive: None,
    };
    let above = Selection {
        max_pitch_exclusive: None,
        min_pitch_inclusive: Some(max_train_deg),
    };
    Ok(SlopeSplit {
        train: domain_data(samples, domain, index, features, below)?.measured,
        test: domain_data(samples, domain, index, features, above)?.measured,
    })
}

/// Fails with a clear error when the library lacks `domain`.
pub fn require_domain(samples: &[Sample], domain: &str) -> Result<(), EvaluationError> {
    if domains(samples).iter().any(|d| d == domain) {
        Ok(())
    } else {
        Err(EvaluationError::MissingDomain(domain.to_string()))
    }
}

/// The paper's Evaluation 1 design: four targets, four sources, and for
/// GPR-conventional the visually similar source of each target.
pub struct TargetComparisonDesign {
    /// Target domains.
    pub targets: Vec<&'static str>,
    /// Source domains.
    pub sources: Vec<&'static str>,
    /// (target, visually similar source) pairs for GPR-conventional.
    pub similar: Vec<(&'static str, &'static str)>,
    /// Maximum training slope (degrees).
    pub max_train_deg: f64,
    /// lam_th.
    pub lambda_threshold: f64,
}

impl TargetComparisonDesign {
    /// The paper's Evaluation 1.
    pub fn paper() -> Self {
        Self {
            targets: vec![
                "rough_sand",
                "gravel_with_sand",
                "sand_over_bedrock",
                "sand_covered_bedrock",
            ],
            sources: vec!["compacted_sand", "small_rocks", "gravel", "bedrock"],
            similar: vec![
                ("rough_sand", "compacted_sand"),
                ("gravel_with_sand", "gravel"),
                ("sand_over_bedrock", "compacted_sand"),
                ("sand_covered_bedrock", "bedrock"),
            ],
            max_train_deg: 5.0,
            lambda_threshold: 0.8,
        }
    }

    /// The visually similar source of `target`.
    pub fn similar_source(&self, target: &str) -> Option<&'static str> {
        self.similar
            .iter()
            .find(|(t, _)| *t == target)
            .map(|(_, s)| *s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples::csv::parse_samples;

    #[test]
    fn slope_split_trains_below_and_tests_at_or_above_without_anchors() {
        let text = "domain,pitch_deg,slip,power_w,anchor\n\
                    t,1,0.1,10,0\nt,4.99,0.2,12,0\nt,5,0.3,15,0\nt,9,0.5,17,0\nt,0,0,,1\nt,30,1,,1\nu,2,0.1,11,0\n";
        let s = parse_samples(text).unwrap();
        let split = slope_split(&s, "t", Index::Slip, 5.0).unwrap();
        assert_eq!(split.train.y(), &[0.1, 0.2]);
        assert_eq!(split.test.y(), &[0.3, 0.5]);
        assert!(!split.train.artificial().iter().any(|&a| a));
        assert!(matches!(
            slope_split(&s, "nope", Index::Slip, 5.0),
            Err(EvaluationError::MissingDomain(_))
        ));
        // A target with no test rows above the split is an error, not an empty table.
        assert!(slope_split(&s, "u", Index::Slip, 5.0).is_err());
    }

    #[test]
    fn paper_design_pairs_every_target_with_a_source() {
        let d = TargetComparisonDesign::paper();
        for t in &d.targets {
            let s = d.similar_source(t).unwrap();
            assert!(d.sources.contains(&s));
            assert!(!d.sources.contains(t));
        }
    }
}

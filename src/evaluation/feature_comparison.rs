//! What roll and roughness add: the leave-one-surface-out protocol of the
//! default learning method run once per feature set (pitch alone, then
//! pitch with roll and roughness), on a library whose samples carry them.

use serde::{Deserialize, Serialize};

use crate::samples::{Feature, Index, Sample, SampleError};
use travd_engine::learning::calibrated::{LearningMethod, RECOMMENDED};

use super::EvaluationError;
use super::context::EvaluationContext;
use super::leave_one_out::{LooReport, run_methods};

/// The feature sets compared: pitch alone, pitch with roll, and all three.
pub fn feature_sets() -> Vec<Vec<Feature>> {
    vec![
        vec![Feature::PitchDeg],
        vec![Feature::PitchDeg, Feature::RollDeg],
        vec![Feature::PitchDeg, Feature::RollDeg, Feature::RoughnessM],
    ]
}

/// One feature set's leave-one-out report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FeatureSetReport {
    /// The model inputs.
    pub features: Vec<Feature>,
    /// The protocol's report (one method: the default).
    pub report: LooReport,
}

/// The comparison.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FeatureComparison {
    /// Index compared.
    pub index: Index,
    /// Learning method.
    pub method: LearningMethod,
    /// One per feature set, in [`feature_sets`] order.
    pub sets: Vec<FeatureSetReport>,
}

/// Runs the comparison for `index` on `samples`.
pub fn run(
    samples: &[Sample],
    seed: u64,
    index: Index,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<FeatureComparison, EvaluationError> {
    // Refused before any fit: a library without the features fails at once.
    let wanted = feature_sets().concat();
    if let Some((s, f)) = samples.iter().find_map(|s| {
        wanted
            .iter()
            .find(|f| s.feature(**f).is_none())
            .map(|f| (s, f))
    }) {
        return Err(SampleError::Invalid(format!(
            "a {} sample at pitch {} lacks {}: the comparison needs a library whose samples carry roll and roughness (travd demo-data --terrain-effects)",
            s.domain,
            s.pitch_deg,
            f.name()
        ))
        .into());
    }
    let sets = feature_sets()
        .into_iter()
        .map(|features| {
            let names: Vec<&str> = features.iter().map(|f| f.name()).collect();
            let label = names.join("+");
            let ctx = EvaluationContext::new(samples, seed)
                .with_learning(RECOMMENDED)
                .with_features(features.clone())
                .with_progress(|step| progress(&format!("{label}: {step}")));
            let report = run_methods(&ctx, index, 0.8, &[RECOMMENDED])?;
            Ok(FeatureSetReport { features, report })
        })
        .collect::<Result<_, EvaluationError>>()?;
    Ok(FeatureComparison {
        index,
        method: RECOMMENDED,
        sets,
    })
}

/// Per target and in total: RMSE, LOGLIK, coverage and width per set.
pub fn markdown(c: &FeatureComparison) -> String {
    let names: Vec<String> = c
        .sets
        .iter()
        .map(|s| {
            s.features
                .iter()
                .map(|f| f.name())
                .collect::<Vec<_>>()
                .join(" + ")
        })
        .collect();
    let mut out = format!(
        "## What roll and roughness add: {} by leave one surface out\n\nThe `{}` method, each surface as target and the other {} as sources, target training below 5 degrees of pitch, test at and above; the references and the transfer models take the features of each column set (ARD squared-exponential kernel for slip). Per set: RMSE, LOGLIK (sum over test points), 95% coverage and mean interval width.\n\n",
        c.index.name(),
        c.method.name(),
        c.sets
            .first()
            .map_or(0, |s| s.report.targets.len().saturating_sub(1)),
    );
    out.push_str("| target | n test |");
    for n in &names {
        out.push_str(&format!(" {n}: RMSE / LOGLIK / coverage / width |"));
    }
    out.push_str("\n|---|---|");
    for _ in &names {
        out.push_str("---|");
    }
    out.push('\n');
    let Some(first) = c.sets.first() else {
        return out;
    };
    for (t, target) in first.report.targets.iter().enumerate() {
        out.push_str(&format!("| {} | {} |", target.target, target.n_test));
        for set in &c.sets {
            let r = &set.report.targets[t];
            let m = &r.methods[0];
            out.push_str(&format!(
                " {:.4} / {:.2} / {:.2} / {:.3} |",
                m.scores.rmse,
                m.scores.loglik,
                m.covered as f64 / r.n_test.max(1) as f64,
                m.mean_width
            ));
        }
        out.push('\n');
    }
    out.push_str("| **all** | |");
    for set in &c.sets {
        let (mut n, mut covered, mut loglik, mut sq, mut width) = (0, 0, 0.0, 0.0, 0.0);
        for r in &set.report.targets {
            let m = &r.methods[0];
            n += r.n_test;
            covered += m.covered;
            loglik += m.scores.loglik;
            sq += m.scores.rmse * m.scores.rmse * r.n_test as f64;
            width += m.mean_width * r.n_test as f64;
        }
        let n = n.max(1) as f64;
        out.push_str(&format!(
            " {:.4} / {:.1} / {:.3} / {:.3} |",
            (sq / n).sqrt(),
            loglik,
            covered as f64 / n,
            width / n
        ));
    }
    out.push('\n');
    out
}

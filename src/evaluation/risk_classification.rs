//! The paper's Evaluation 4: High/Low risk labels (eqs. 16-17) on the test
//! slopes of each target, recall and precision of the High class as the
//! probability threshold p_th varies.

use serde::{Deserialize, Serialize};

use crate::samples::Index;
use travd_engine::learning::search::{LearningOptions, learn};
use travd_engine::metrics::ConfusionMatrix;
use travd_engine::mixture::risk::{label, p_risk};

use super::EvaluationError;
use super::context::EvaluationContext;
use super::curves::{points_of, slope_grid};
use super::protocol::{TargetComparisonDesign, slope_split};

/// The p_th values of the paper's Figure 15.
pub const P_THRESHOLDS: [f64; 8] = [0.01, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5];

/// One p_th's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThresholdResult {
    /// p_th.
    pub p_threshold: f64,
    /// Counts.
    pub confusion: ConfusionMatrix,
    /// Recall of High (None when no test point is truly High).
    pub recall: Option<f64>,
    /// Precision of High (None when nothing is predicted High).
    pub precision: Option<f64>,
}

/// One target's sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetRisk {
    /// Target domain.
    pub target: String,
    /// Test points truly High (slip >= y_th).
    pub n_high: usize,
    /// Test points.
    pub n_test: usize,
    /// Per p_th.
    pub thresholds: Vec<ThresholdResult>,
    /// Slopes of the risk curve (degrees).
    pub slope: Vec<f64>,
    /// P(slip >= y_th) along `slope`.
    pub p_risk_along_slope: Vec<f64>,
    /// Test points (pitch, slip).
    pub test: Vec<[f64; 2]>,
}

/// Evaluation 4's report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RiskReport {
    /// y_th.
    pub y_threshold: f64,
    /// Seed.
    pub seed: u64,
    /// Per target.
    pub targets: Vec<TargetRisk>,
}

/// Runs Evaluation 4 on slip with `y_threshold` (the paper: 0.6).
pub fn run(
    ctx: &EvaluationContext<'_>,
    design: &TargetComparisonDesign,
    y_threshold: f64,
) -> Result<RiskReport, EvaluationError> {
    let sources = ctx.sources(&design.sources, Index::Slip)?;
    let options = LearningOptions {
        lambda_threshold: design.lambda_threshold,
        seed: ctx.seed(),
        method: ctx.learning(),
        ..LearningOptions::default()
    };
    let grid = slope_grid();
    let mut targets = Vec::new();
    for &target in &design.targets {
        let split = slope_split(ctx.samples(), target, Index::Slip, design.max_train_deg)?;
        let model = learn(&sources, &split.train, &options)?.model;
        let risk_at = |x: faer::MatRef<'_, f64>| -> Result<Vec<f64>, EvaluationError> {
            let prediction = model.predict(x)?;
            Ok((0..prediction.len())
                .map(|i| p_risk(&prediction.observation(i), y_threshold))
                .collect())
        };
        let risks = risk_at(split.test.x())?;
        let thresholds = P_THRESHOLDS
            .iter()
            .map(|&p_th| {
                let labels: Vec<_> = risks.iter().map(|&r| label(r, p_th)).collect();
                let confusion = ConfusionMatrix::tally(&labels, split.test.y(), y_threshold)?;
                Ok(ThresholdResult {
                    p_threshold: p_th,
                    recall: confusion.recall(),
                    precision: confusion.precision(),
                    confusion,
                })
            })
            .collect::<Result<Vec<_>, EvaluationError>>()?;
        targets.push(TargetRisk {
            target: target.to_string(),
            n_high: split.test.y().iter().filter(|&&y| y >= y_threshold).count(),
            n_test: split.test.len(),
            thresholds,
            slope: (0..grid.nrows()).map(|i| grid[(i, 0)]).collect(),
            p_risk_along_slope: risk_at(grid.as_ref())?,
            test: points_of(&split.test),
        });
    }
    Ok(RiskReport {
        y_threshold,
        seed: ctx.seed(),
        targets,
    })
}

/// The report as Markdown: recall and precision per target and p_th.
pub fn markdown(report: &RiskReport) -> String {
    let fmt = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.3}"));
    let mut s = format!(
        "## Evaluation 4: risk classification (slip >= {} is High)\n\nMS-TGPR trained below 5 degrees, labels on the test slopes; seed {}.\n\n\
         | target | truly High / test | p_th | TP | FP | FN | TN | recall | precision |\n|---|---|---|---|---|---|---|---|---|\n",
        report.y_threshold, report.seed
    );
    for t in &report.targets {
        for r in &t.thresholds {
            let c = r.confusion;
            s.push_str(&format!(
                "| {} | {} / {} | {} | {} | {} | {} | {} | {} | {} |\n",
                t.target,
                t.n_high,
                t.n_test,
                r.p_threshold,
                c.true_high,
                c.false_high,
                c.false_low,
                c.true_low,
                fmt(r.recall),
                fmt(r.precision)
            ));
        }
    }
    s
}

//! The paper's Evaluation 3: how the slope range of the target training data
//! and the threshold lam_th change the learned model. All other surfaces are
//! sources; target rows below each maximum slope train, the rest test.

use serde::{Deserialize, Serialize};

use crate::samples::Index;
use crate::samples::selection::domains;
use travd_engine::learning::search::{LearningOptions, learn};

use super::EvaluationError;
use super::context::EvaluationContext;
use super::protocol::{TargetComparisonDesign, slope_split};
use super::scoring::{Scores, mixtures_of, score};

/// Maximum training slopes (degrees).
pub const MAX_SLOPES: [f64; 8] = [2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0];
/// lam_th values; -1 admits every source, the paper's -inf.
pub const THRESHOLDS: [f64; 5] = [-1.0, 0.0, 0.5, 0.8, 0.9];
/// Fewer test points than this make a cell too thin to report.
pub const MIN_TEST: usize = 5;

/// One (lam_th, maximum slope) cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RangeCell {
    /// lam_th (-1 means every source, -inf in the paper).
    pub lambda_threshold: f64,
    /// Maximum training slope.
    pub max_train_deg: f64,
    /// Training rows.
    pub n_train: usize,
    /// Scores, or None where the split leaves too little to train or test.
    pub scores: Option<Scores>,
}

/// One target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetRange {
    /// Target.
    pub target: String,
    /// Sources used.
    pub sources: Vec<String>,
    /// Cells, thresholds outer, slopes inner.
    pub cells: Vec<RangeCell>,
}

/// Evaluation 3's report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingRangeReport {
    /// Seed.
    pub seed: u64,
    /// Per target.
    pub targets: Vec<TargetRange>,
}

/// Runs Evaluation 3 on slip.
pub fn run(
    ctx: &EvaluationContext<'_>,
    design: &TargetComparisonDesign,
) -> Result<TrainingRangeReport, EvaluationError> {
    let mut targets = Vec::new();
    for &target in &design.targets {
        let truth = ctx.reference(target, Index::Slip)?;
        let pool: Vec<String> = domains(ctx.samples())
            .into_iter()
            .filter(|d| d != target)
            .collect();
        let sources = ctx.sources(&pool, Index::Slip)?;
        let mut cells = Vec::new();
        for &threshold in &THRESHOLDS {
            ctx.progress(&format!("evaluation 3: {target}, lam_th {threshold}"));
            let options = LearningOptions {
                lambda_threshold: threshold,
                seed: ctx.seed(),
                method: ctx.learning(),
                ..LearningOptions::default()
            };
            for &max_deg in &MAX_SLOPES {
                let (n_train, scores) =
                    match slope_split(ctx.samples(), target, Index::Slip, max_deg) {
                        Ok(split) if split.train.len() >= 2 && split.test.len() >= MIN_TEST => {
                            let learned = learn(&sources, &split.train, &options)?;
                            let predictive = mixtures_of(&learned.model.predict(split.test.x())?);
                            (
                                split.train.len(),
                                Some(score(&predictive, &split.test, &truth.model)?),
                            )
                        }
                        Ok(split) => (split.train.len(), None),
                        // No rows on one side of this split: nothing to report.
                        Err(EvaluationError::Samples(_)) => (0, None),
                        Err(e) => return Err(e),
                    };
                cells.push(RangeCell {
                    lambda_threshold: threshold,
                    max_train_deg: max_deg,
                    n_train,
                    scores,
                });
            }
        }
        targets.push(TargetRange {
            target: target.to_string(),
            sources: pool,
            cells,
        });
    }
    Ok(TrainingRangeReport {
        seed: ctx.seed(),
        targets,
    })
}

/// As Markdown: RMSE and KLD per maximum slope, one row per (target, lam_th).
pub fn markdown(report: &TrainingRangeReport) -> String {
    let mut s = String::from(
        "## Evaluation 3: slope range of the target training data and lam_th (slip)\n\n\
         Every other surface is a source; target rows below the maximum slope train, the rest test. Cells: RMSE / KLD; `-` where the split leaves fewer than 5 test points. lam_th = -1 admits every source (the paper's -inf).\n\n| target | lam_th |",
    );
    for d in MAX_SLOPES {
        s.push_str(&format!(" < {d} deg |"));
    }
    s.push_str("\n|---|---|");
    for _ in MAX_SLOPES {
        s.push_str("---|");
    }
    s.push('\n');
    for t in &report.targets {
        for &threshold in &THRESHOLDS {
            s.push_str(&format!("| {} | {} |", t.target, threshold));
            for c in t.cells.iter().filter(|c| c.lambda_threshold == threshold) {
                match &c.scores {
                    Some(sc) => s.push_str(&format!(" {:.3} / {:.1} |", sc.rmse, sc.kld)),
                    None => s.push_str(" - |"),
                }
            }
            s.push('\n');
        }
    }
    s
}

//! The paper's Evaluation 1: GPR-naive, GPR-conventional and MS-TGPR on
//! four targets trained below 5 degrees and tested above.

use serde::{Deserialize, Serialize};

use crate::samples::selection::{Selection, domain_data};
use crate::samples::{Feature, Index};
use travd_engine::learning::baselines::{gpr_conventional, gpr_naive};
use travd_engine::learning::search::{LearningOptions, learn};
use travd_engine::mixture::gaussian_mixture::Mixture;

use super::EvaluationError;
use super::context::EvaluationContext;
use super::curves::{Curve, points_of, slope_grid};
use super::protocol::{TargetComparisonDesign, slope_split};
use super::scoring::{Scores, gaussians_of, mixtures_of, score};

/// One source's learned similarity for a target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Similarity {
    /// Source domain.
    pub source: String,
    /// Learned lambda.
    pub lambda: f64,
    /// Mixture weight.
    pub weight: f64,
}

/// Results for one target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetResult {
    /// Target domain.
    pub target: String,
    /// Training rows (pitch below the split).
    pub n_train: usize,
    /// GPR-naive.
    pub gpr_naive: Scores,
    /// GPR-conventional.
    pub gpr_conventional: Scores,
    /// The source GPR-conventional borrowed from.
    pub conventional_source: String,
    /// MS-TGPR.
    pub ms_tgpr: Scores,
    /// Learned similarities and weights.
    pub similarities: Vec<Similarity>,
    /// Learned target noise sd.
    pub sigma_t: f64,
    /// Training points (pitch, value).
    pub train: Vec<[f64; 2]>,
    /// Test points (pitch, value).
    pub test: Vec<[f64; 2]>,
    /// Each method's predictive curve along the slope grid.
    pub curves: Vec<Curve>,
}

/// Evaluation 1's report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetComparisonReport {
    /// Index evaluated.
    pub index: Index,
    /// Seed of fits and searches.
    pub seed: u64,
    /// lam_th used.
    pub lambda_threshold: f64,
    /// Split slope.
    pub max_train_deg: f64,
    /// Per target.
    pub targets: Vec<TargetResult>,
}

/// Runs Evaluation 1 (or 5, for power) for `index` under `design`.
pub fn run(
    ctx: &EvaluationContext<'_>,
    design: &TargetComparisonDesign,
    index: Index,
) -> Result<TargetComparisonReport, EvaluationError> {
    let sources = ctx.sources(&design.sources, index)?;
    let mut targets = Vec::new();
    for &target in &design.targets {
        targets.push(compare_target(ctx, design, index, &sources, target)?);
    }
    Ok(TargetComparisonReport {
        index,
        seed: ctx.seed(),
        lambda_threshold: design.lambda_threshold,
        max_train_deg: design.max_train_deg,
        targets,
    })
}

/// The report as a Markdown table under `title` (the paper's Tables 3, 4
/// and 6).
pub fn markdown(title: &str, report: &TargetComparisonReport) -> String {
    let mut s = format!(
        "## {title} ({})\n\n\
         Target training data below {} degrees, test at or above; lam_th = {}; seed {}.\n\n\
         | target | n_train | n_test | method | RMSE | LOGLIK | KLD |\n|---|---|---|---|---|---|---|\n",
        report.index.name(),
        report.max_train_deg,
        report.lambda_threshold,
        report.seed
    );
    for t in &report.targets {
        let conventional = format!("GPR-conventional (+{})", t.conventional_source);
        for (name, sc) in [
            ("GPR-naive", &t.gpr_naive),
            (conventional.as_str(), &t.gpr_conventional),
            ("MS-TGPR", &t.ms_tgpr),
        ] {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {:.3} | {:.2} | {:.2} |\n",
                t.target, t.n_train, sc.n_test, name, sc.rmse, sc.loglik, sc.kld
            ));
        }
    }
    s.push_str("\nLearned similarity lambda (weight) per source:\n\n| target |");
    if let Some(first) = report.targets.first() {
        for sim in &first.similarities {
            s.push_str(&format!(" {} |", sim.source));
        }
        s.push_str(" sigma_T |\n|---|");
        for _ in &first.similarities {
            s.push_str("---|");
        }
        s.push_str("---|\n");
    }
    for t in &report.targets {
        s.push_str(&format!("| {} |", t.target));
        for sim in &t.similarities {
            s.push_str(&format!(" {:.3} ({:.3}) |", sim.lambda, sim.weight));
        }
        s.push_str(&format!(" {:.4} |\n", t.sigma_t));
    }
    s
}

/// One target's comparison: GPR-naive, GPR-conventional with its visually
/// similar source, and MS-TGPR, trained below `max_train_deg` and scored
/// at and above it.
fn compare_target(
    ctx: &EvaluationContext<'_>,
    design: &TargetComparisonDesign,
    index: Index,
    sources: &[travd_engine::learning::search::SourceModel],
    target: &str,
) -> Result<TargetResult, EvaluationError> {
    let samples = ctx.samples();
    let fit = ctx.fit_options();
    let kind = ctx.kernel(index);
    let grid = slope_grid();
    let split = slope_split(samples, target, index, design.max_train_deg)?;
    let truth = ctx.reference(target, index)?;
    let similar = design.similar_source(target).ok_or_else(|| {
        EvaluationError::MissingDomain(format!("visually similar source of {target}"))
    })?;
    let similar_data = domain_data(
        samples,
        similar,
        index,
        &[Feature::PitchDeg],
        Selection::all(),
    )?
    .measured;

    let naive = gpr_naive(&split.train, kind, fit)?;
    let conventional =
        gpr_conventional(&split.train, &similar_data, design.max_train_deg, kind, fit)?;
    let options = LearningOptions {
        lambda_threshold: design.lambda_threshold,
        seed: ctx.seed(),
        method: ctx.learning(),
        ..LearningOptions::default()
    };
    let learned = learn(sources, &split.train, &options)?;
    let test_x = split.test.x();
    let methods: Vec<(String, Vec<Mixture>, Vec<Mixture>)> = vec![
        (
            "GPR-naive".into(),
            gaussians_of(&naive.predict(test_x)?),
            gaussians_of(&naive.predict(grid.as_ref())?),
        ),
        (
            format!("GPR-conventional (+{similar})"),
            gaussians_of(&conventional.predict(test_x)?),
            gaussians_of(&conventional.predict(grid.as_ref())?),
        ),
        (
            "MS-TGPR".into(),
            mixtures_of(&learned.model.predict(test_x)?),
            mixtures_of(&learned.model.predict(grid.as_ref())?),
        ),
    ];
    let mut scores = Vec::new();
    let mut curves = Vec::new();
    for (name, at_test, along) in &methods {
        scores.push(score(at_test, &split.test, &truth.model)?);
        curves.push(Curve::of(name, grid.as_ref(), along));
    }
    Ok(TargetResult {
        target: target.to_string(),
        n_train: split.train.len(),
        gpr_naive: scores[0],
        gpr_conventional: scores[1],
        conventional_source: similar.to_string(),
        ms_tgpr: scores[2],
        similarities: learned
            .model
            .sources()
            .iter()
            .map(|s| Similarity {
                source: s.source.to_string(),
                lambda: s.lambda,
                weight: s.weight,
            })
            .collect(),
        sigma_t: learned.sigma_t,
        train: points_of(&split.train),
        test: points_of(&split.test),
        curves,
    })
}

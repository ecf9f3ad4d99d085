//! The paper's Evaluation 1: GPR-naive, GPR-conventional and MS-TGPR on
//! four targets trained below 5 degrees and tested above.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::engine::baselines::{gpr_conventional, gpr_naive};
use crate::engine::fit::FitOptions;
use crate::engine::learning::{LearningOptions, SourceModel, learn};
use crate::engine::reference::ReferenceGpr;
use crate::samples::selection::{Selection, domain_data};
use crate::samples::{Feature, Index, Sample};

use super::EvaluationError;
use super::protocol::{TargetComparisonDesign, require_domain, slope_split};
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

/// Fits the reference GPR of `domain` on all its data with its anchors.
pub fn reference_model(
    samples: &[Sample],
    domain: &str,
    index: Index,
    fit: &FitOptions,
) -> Result<ReferenceGpr, EvaluationError> {
    require_domain(samples, domain)?;
    let data = domain_data(
        samples,
        domain,
        index,
        &[Feature::PitchDeg],
        Selection::all(),
    )?;
    Ok(ReferenceGpr::fit(
        domain,
        &data.measured,
        &data.anchors,
        index.default_kernel(),
        fit,
    )?)
}

/// Runs Evaluation 1 for `index` under `design`.
pub fn run(
    samples: &[Sample],
    design: &TargetComparisonDesign,
    index: Index,
    seed: u64,
) -> Result<TargetComparisonReport, EvaluationError> {
    let fit = FitOptions {
        seed,
        ..FitOptions::default()
    };
    let mut sources = Vec::new();
    for &name in &design.sources {
        let reference = reference_model(samples, name, index, &fit)?;
        sources.push(SourceModel {
            name: name.to_string(),
            model: Arc::new(reference.model),
        });
    }
    let kind = index.default_kernel();
    let mut targets = Vec::new();
    for &target in &design.targets {
        let split = slope_split(samples, target, index, design.max_train_deg)?;
        let truth = reference_model(samples, target, index, &fit)?.model;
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

        let naive = gpr_naive(&split.train, kind, &fit)?;
        let naive_scores = score(
            &gaussians_of(&naive.predict(split.test.x())?),
            &split.test,
            &truth,
        )?;
        let conventional = gpr_conventional(
            &split.train,
            &similar_data,
            design.max_train_deg,
            kind,
            &fit,
        )?;
        let conventional_scores = score(
            &gaussians_of(&conventional.predict(split.test.x())?),
            &split.test,
            &truth,
        )?;
        let options = LearningOptions {
            lambda_threshold: design.lambda_threshold,
            seed,
            ..LearningOptions::default()
        };
        let learned = learn(&sources, &split.train, &options)?;
        let ms_scores = score(
            &mixtures_of(&learned.model.predict(split.test.x())?),
            &split.test,
            &truth,
        )?;
        targets.push(TargetResult {
            target: target.to_string(),
            n_train: split.train.len(),
            gpr_naive: naive_scores,
            gpr_conventional: conventional_scores,
            conventional_source: similar.to_string(),
            ms_tgpr: ms_scores,
            similarities: learned
                .model
                .sources()
                .iter()
                .map(|s| Similarity {
                    source: s.source.clone(),
                    lambda: s.lambda,
                    weight: s.weight,
                })
                .collect(),
            sigma_t: learned.sigma_t,
        });
    }
    Ok(TargetComparisonReport {
        index,
        seed,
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

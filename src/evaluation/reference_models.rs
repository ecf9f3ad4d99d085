//! The reference GPRs of every surface (the paper's Table 2 and Figs. 6/7):
//! fitted on 75% of a surface's measured samples plus its anchors, scored on
//! the other 25%.

use serde::{Deserialize, Serialize};

use crate::samples::selection::{Selection, domain_data, domains};
use crate::samples::{Feature, Index};
use travd_engine::learning::reference::ReferenceGpr;
use travd_engine::metrics::{loglik, rmse};
use travd_engine::mixture::gaussian_mixture::Mixture;

use super::EvaluationError;
use super::context::EvaluationContext;
use super::curves::{Curve, points_of, slope_grid};

/// Every fourth measured sample (in file order) is held out: 25%, spread
/// over all tilts, reproducible without a random draw.
pub fn is_held_out(j: usize) -> bool {
    j % 4 == 3
}

/// One surface and index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceResult {
    /// Surface.
    pub domain: String,
    /// Index.
    pub index: Index,
    /// Training samples (measured, without anchors).
    pub n_train: usize,
    /// Anchors used.
    pub n_anchors: usize,
    /// Test samples.
    pub n_test: usize,
    /// RMSE on the test samples.
    pub rmse: f64,
    /// LOGLIK on the test samples.
    pub loglik: f64,
    /// Mean +/- 2 sd along the slope.
    pub curve: Curve,
    /// Training points (pitch, value).
    pub train: Vec<[f64; 2]>,
    /// Test points.
    pub test: Vec<[f64; 2]>,
}

/// The reference models of every surface for slip and power.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceReport {
    /// Seed.
    pub seed: u64,
    /// Per surface and index.
    pub results: Vec<ReferenceResult>,
}

/// Fits and scores every surface's reference GPR for slip and power.
pub fn run(ctx: &EvaluationContext<'_>) -> Result<ReferenceReport, EvaluationError> {
    let grid = slope_grid();
    let mut results = Vec::new();
    for index in [Index::Slip, Index::Power] {
        for domain in domains(ctx.samples()) {
            ctx.progress(&format!("reference GPR {domain} ({})", index.name()));
            let all = domain_data(
                ctx.samples(),
                &domain,
                index,
                &[Feature::PitchDeg],
                Selection::all(),
            )?;
            let (train_idx, test_idx): (Vec<usize>, Vec<usize>) =
                (0..all.measured.len()).partition(|&j| !is_held_out(j));
            let train = all.measured.subset(&train_idx)?;
            let test = all.measured.subset(&test_idx)?;
            let reference = ReferenceGpr::fit(
                &domain,
                &train,
                &all.anchors,
                ctx.kernel(index),
                ctx.fit_options(),
            )?;
            let p = reference.model.predict(test.x())?;
            let predictive: Vec<Mixture> = p
                .mean
                .iter()
                .zip(&p.variance)
                .map(|(&m, &v)| Mixture::gaussian(m, v))
                .collect();
            let along = reference.model.predict(grid.as_ref())?;
            results.push(ReferenceResult {
                domain: domain.clone(),
                index,
                n_train: train.len(),
                n_anchors: all.anchors.len(),
                n_test: test.len(),
                rmse: rmse(&p.mean, test.y())?,
                loglik: loglik(&predictive, test.y())?,
                curve: Curve::two_sd(&domain, grid.as_ref(), &along.mean, &along.variance),
                train: points_of(&train),
                test: points_of(&test),
            });
        }
    }
    Ok(ReferenceReport {
        seed: ctx.seed(),
        results,
    })
}

/// Table 2 as Markdown.
pub fn markdown(report: &ReferenceReport) -> String {
    let mut s = String::from(
        "## Reference GPR models (Table 2, Figs. 6/7)\n\n75% of each surface's measured samples (plus its slip anchors) train, every fourth sample tests.\n\n\
         | surface | slip RMSE | slip LOGLIK | power RMSE | power LOGLIK | n_train | n_test |\n|---|---|---|---|---|---|---|\n",
    );
    let find = |d: &str, i: Index| {
        report
            .results
            .iter()
            .find(|r| r.domain == d && r.index == i)
    };
    for r in report.results.iter().filter(|r| r.index == Index::Slip) {
        let power = find(&r.domain, Index::Power);
        s.push_str(&format!(
            "| {} | {:.3} | {:.2} | {} | {} | {} | {} |\n",
            r.domain,
            r.rmse,
            r.loglik,
            power.map_or("n/a".into(), |p| format!("{:.3}", p.rmse)),
            power.map_or("n/a".into(), |p| format!("{:.2}", p.loglik)),
            r.n_train,
            r.n_test
        ));
    }
    s
}

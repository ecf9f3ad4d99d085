//! The paper's Evaluation 2: how the number of source domains changes the
//! learned model. For each target, N sources drawn from the other surfaces,
//! 20 random sets per N (every set when there are fewer).

use serde::{Deserialize, Serialize};

use crate::samples::Index;
use crate::samples::selection::domains;
use travd_engine::base::rng::SeededRng;
use travd_engine::learning::search::{LearningOptions, learn};

use super::EvaluationError;
use super::context::EvaluationContext;
use super::protocol::{TargetComparisonDesign, slope_split};
use super::scoring::{Scores, mixtures_of, score};

/// Source-set sizes of the paper.
pub const SOURCE_COUNTS: [usize; 5] = [1, 2, 3, 5, 8];
/// Random sets per size.
pub const SETS_PER_COUNT: usize = 20;

/// Summary over the sets of one size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CountSummary {
    /// N.
    pub n_sources: usize,
    /// Sets evaluated.
    pub sets: usize,
    /// Mean RMSE over sets.
    pub rmse_mean: f64,
    /// Sd of RMSE over sets.
    pub rmse_sd: f64,
    /// Mean KLD over sets.
    pub kld_mean: f64,
    /// Sd of KLD over sets.
    pub kld_sd: f64,
    /// Every set with its scores.
    pub per_set: Vec<(Vec<String>, Scores)>,
}

/// One target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetSourceCount {
    /// Target.
    pub target: String,
    /// Per N.
    pub counts: Vec<CountSummary>,
}

/// Evaluation 2's report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SourceCountReport {
    /// Seed.
    pub seed: u64,
    /// lam_th.
    pub lambda_threshold: f64,
    /// Per target.
    pub targets: Vec<TargetSourceCount>,
}

/// The index sets of size `k` from `0..n`, lexicographic.
fn combinations(n: usize, k: usize) -> Vec<Vec<usize>> {
    fn rec(start: usize, n: usize, k: usize, cur: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
        if cur.len() == k {
            out.push(cur.clone());
            return;
        }
        for i in start..n {
            cur.push(i);
            rec(i + 1, n, k, cur, out);
            cur.pop();
        }
    }
    let mut out = Vec::new();
    rec(0, n, k, &mut Vec::new(), &mut out);
    out
}

/// `count` distinct sets of size `k` from `0..n` (all of them when there are
/// no more than `count`), drawn reproducibly from `seed`.
pub fn source_sets(n: usize, k: usize, count: usize, seed: u64) -> Vec<Vec<usize>> {
    let mut all = combinations(n, k);
    if all.len() <= count {
        return all;
    }
    // Seeded Fisher-Yates, then the first `count`.
    let mut rng = SeededRng::new(seed);
    for i in (1..all.len()).rev() {
        let j = (rng.uniform() * (i + 1) as f64) as usize;
        all.swap(i, j.min(i));
    }
    all.truncate(count);
    all
}

fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Runs Evaluation 2 on slip.
pub fn run(
    ctx: &EvaluationContext<'_>,
    design: &TargetComparisonDesign,
) -> Result<SourceCountReport, EvaluationError> {
    let options = LearningOptions {
        lambda_threshold: design.lambda_threshold,
        seed: ctx.seed(),
        method: ctx.learning(),
        ..LearningOptions::default()
    };
    let mut targets = Vec::new();
    for &target in &design.targets {
        let split = slope_split(ctx.samples(), target, Index::Slip, design.max_train_deg)?;
        let truth = ctx.reference(target, Index::Slip)?;
        let pool: Vec<String> = domains(ctx.samples())
            .into_iter()
            .filter(|d| d != target)
            .collect();
        let models = ctx.sources(&pool, Index::Slip)?;
        let mut counts = Vec::new();
        for &n in SOURCE_COUNTS.iter().filter(|&&n| n <= pool.len()) {
            ctx.progress(&format!("evaluation 2: {target}, {n} sources"));
            let mut per_set = Vec::new();
            for set in source_sets(pool.len(), n, SETS_PER_COUNT, ctx.seed() ^ n as u64) {
                let chosen: Vec<_> = set.iter().map(|&i| models[i].clone()).collect();
                let learned = learn(&chosen, &split.train, &options)?;
                let scores = score(
                    &mixtures_of(&learned.model.predict(split.test.x())?),
                    &split.test,
                    &truth.model,
                )?;
                per_set.push((set.iter().map(|&i| pool[i].clone()).collect(), scores));
            }
            let (rmse_mean, rmse_sd) =
                mean_sd(&per_set.iter().map(|(_, s)| s.rmse).collect::<Vec<_>>());
            let (kld_mean, kld_sd) =
                mean_sd(&per_set.iter().map(|(_, s)| s.kld).collect::<Vec<_>>());
            counts.push(CountSummary {
                n_sources: n,
                sets: per_set.len(),
                rmse_mean,
                rmse_sd,
                kld_mean,
                kld_sd,
                per_set,
            });
        }
        targets.push(TargetSourceCount {
            target: target.to_string(),
            counts,
        });
    }
    Ok(SourceCountReport {
        seed: ctx.seed(),
        lambda_threshold: design.lambda_threshold,
        targets,
    })
}

/// As Markdown.
pub fn markdown(report: &SourceCountReport) -> String {
    let mut s = format!(
        "## Evaluation 2: number of source domains (slip)\n\nSources drawn from the surfaces other than the target, {SETS_PER_COUNT} random sets per N (every set when fewer exist); lam_th = {}; mean (sd) over sets.\n\n\
         | target | N | sets | RMSE | KLD |\n|---|---|---|---|---|\n",
        report.lambda_threshold
    );
    for t in &report.targets {
        for c in &t.counts {
            s.push_str(&format!(
                "| {} | {} | {} | {:.3} ({:.3}) | {:.1} ({:.1}) |\n",
                t.target, c.n_sources, c.sets, c.rmse_mean, c.rmse_sd, c.kld_mean, c.kld_sd
            ));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn source_sets_are_distinct_reproducible_and_complete_when_few() {
        assert_eq!(source_sets(8, 1, 20, 1).len(), 8);
        assert_eq!(source_sets(8, 8, 20, 1), vec![(0..8).collect::<Vec<_>>()]);
        let sets = source_sets(8, 3, 20, 7);
        assert_eq!(sets.len(), 20);
        assert_eq!(sets, source_sets(8, 3, 20, 7));
        let mut unique = sets.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), 20);
        assert!(sets.iter().all(|s| s.len() == 3
            && s.windows(2).all(|w| w[0] < w[1])
            && s.iter().all(|&i| i < 8)));
        assert_eq!(combinations(5, 2).len(), 10);
    }
}

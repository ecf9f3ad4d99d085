//! Leave one surface out: every surface of the library in turn as
//! the target, all the others as sources, target training below 5 degrees,
//! test at and above; each learning method scored by RMSE, LOGLIK, KLD, the
//! share of test points inside its 95% interval and the interval's mean
//! width (coverage is never bought with useless intervals), the PIT values
//! of the test points, and (slip) the recall of truly high slip at
//! p_th = 0.1.

use serde::{Deserialize, Serialize};

use crate::samples::Index;
use crate::samples::selection::domains;
use travd_engine::learning::calibrated::LearningMethod;
use travd_engine::learning::search::{LearningOptions, learn};
use travd_engine::metrics::ConfusionMatrix;
use travd_engine::mixture::risk::{label, p_risk};

use super::EvaluationError;
use super::context::EvaluationContext;
use super::protocol::slope_split_on;
use super::scoring::{Scores, mixtures_of, score};

/// Target training below this slope (degrees).
pub const MAX_TRAIN_DEG: f64 = 5.0;
/// High slip at or above this.
pub const Y_THRESHOLD: f64 = 0.6;
/// Risk label threshold for the recall column.
pub const P_THRESHOLD: f64 = 0.1;
/// Nominal level of the interval whose coverage is reported.
pub const LEVEL: f64 = 0.95;

/// One method on one target.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MethodResult {
    /// Method name.
    pub method: LearningMethod,
    /// RMSE, LOGLIK, KLD.
    pub scores: Scores,
    /// Test points inside the central 95% interval.
    pub covered: usize,
    /// Mean width of the central 95% interval over the test points.
    pub mean_width: f64,
    /// The probability integral transform of each test point, F(y): a
    /// calibrated method's are uniform on [0, 1].
    pub pit: Vec<f64>,
    /// Weight of the components with lam below lam_th: how much of the
    /// mixture says no source is similar.
    pub dissimilar_weight: f64,
    /// High-slip confusion at p_th (slip only).
    pub confusion: Option<ConfusionMatrix>,
    /// The weights it gave, per source.
    pub weights: Vec<(String, f64)>,
}

/// One target.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TargetLoo {
    /// Target surface.
    pub target: String,
    /// Training points.
    pub n_train: usize,
    /// Test points.
    pub n_test: usize,
    /// One per method run, in the order run ([`LearningMethod::ALL`] for
    /// the full protocol).
    pub methods: Vec<MethodResult>,
}

/// The evaluation for one index.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LooReport {
    /// Index.
    pub index: Index,
    /// Seed.
    pub seed: u64,
    /// lam_th.
    pub lambda_threshold: f64,
    /// Per target.
    pub targets: Vec<TargetLoo>,
}

/// Runs the protocol for `index` with every method.
pub fn run(
    ctx: &EvaluationContext<'_>,
    index: Index,
    lambda_threshold: f64,
) -> Result<LooReport, EvaluationError> {
    run_methods(ctx, index, lambda_threshold, &LearningMethod::ALL)
}

/// Runs the protocol for `index` with `methods`, on the context's features.
pub fn run_methods(
    ctx: &EvaluationContext<'_>,
    index: Index,
    lambda_threshold: f64,
    methods_run: &[LearningMethod],
) -> Result<LooReport, EvaluationError> {
    let all = domains(ctx.samples());
    let mut targets = Vec::new();
    for target in &all {
        ctx.progress(&format!("leave-one-out: {} {target}", index.name()));
        let names: Vec<&String> = all.iter().filter(|d| *d != target).collect();
        let sources = ctx.sources(&names, index)?;
        let split = slope_split_on(ctx.samples(), target, index, MAX_TRAIN_DEG, ctx.features())?;
        let truth = ctx.reference(target, index)?;
        let mut methods = Vec::new();
        for &method in methods_run {
            let options = LearningOptions {
                lambda_threshold,
                seed: ctx.seed(),
                method,
                ..LearningOptions::default()
            };
            let learned = learn(&sources, &split.train, &options)?;
            let prediction = learned.model.predict(split.test.x())?;
            let at_test = mixtures_of(&prediction);
            let intervals: Vec<(f64, f64)> =
                at_test.iter().map(|m| m.central_interval(LEVEL)).collect();
            let covered = intervals
                .iter()
                .zip(split.test.y())
                .filter(|((lo, hi), y)| lo <= *y && *y <= hi)
                .count();
            let mean_width = intervals.iter().map(|(lo, hi)| hi - lo).sum::<f64>()
                / intervals.len().max(1) as f64;
            let pit = at_test
                .iter()
                .zip(split.test.y())
                .map(|(m, &y)| m.cdf(y))
                .collect();
            let confusion = if index == Index::Slip {
                let labels: Vec<_> = at_test
                    .iter()
                    .map(|m| label(p_risk(m, Y_THRESHOLD), P_THRESHOLD))
                    .collect();
                Some(ConfusionMatrix::tally(
                    &labels,
                    split.test.y(),
                    Y_THRESHOLD,
                )?)
            } else {
                None
            };
            methods.push(MethodResult {
                method,
                scores: score(&at_test, &split.test, &truth.model)?,
                covered,
                mean_width,
                pit,
                dissimilar_weight: learned.model.weight_below(lambda_threshold),
                confusion,
                weights: learned
                    .model
                    .sources()
                    .iter()
                    .map(|s| (s.source.to_string(), s.weight))
                    .collect(),
            });
        }
        targets.push(TargetLoo {
            target: target.clone(),
            n_train: split.train.len(),
            n_test: split.test.len(),
            methods,
        });
    }
    Ok(LooReport {
        index,
        seed: ctx.seed(),
        lambda_threshold,
        targets,
    })
}

/// How a method did against the paper's over all targets.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MethodSummary {
    /// Method.
    pub method: LearningMethod,
    /// Targets where its LOGLIK beats the paper's.
    pub loglik_wins: usize,
    /// Targets where its high-slip recall is below the paper's.
    pub recall_losses: Vec<String>,
    /// Coverage of the 95% interval over all test points.
    pub coverage: f64,
    /// Mean 95% interval width over all test points.
    pub mean_width: f64,
    /// The target it covers worst, and the coverage over all the others'
    /// test points: how much one target outside the library weighs.
    pub coverage_without_worst: (String, f64),
    /// Sum of LOGLIK over targets.
    pub loglik_total: f64,
}

/// The per-method summary of a report.
pub fn summarize(report: &LooReport) -> Vec<MethodSummary> {
    LearningMethod::ALL
        .iter()
        .enumerate()
        .map(|(m, &method)| {
            let mut wins = 0;
            let mut losses = Vec::new();
            let (mut covered, mut total, mut loglik, mut width) = (0, 0, 0.0, 0.0);
            for t in &report.targets {
                let (paper, this) = (&t.methods[0], &t.methods[m]);
                if this.scores.loglik > paper.scores.loglik {
                    wins += 1;
                }
                let recall = |r: &MethodResult| r.confusion.and_then(|c| c.recall());
                if let (Some(p), Some(r)) = (recall(paper), recall(this))
                    && r < p
                {
                    losses.push(t.target.clone());
                }
                covered += this.covered;
                total += t.n_test;
                width += this.mean_width * t.n_test as f64;
                loglik += this.scores.loglik;
            }
            let worst = report
                .targets
                .iter()
                .min_by(|a, b| {
                    let share =
                        |t: &TargetLoo| t.methods[m].covered as f64 / t.n_test.max(1) as f64;
                    share(a).total_cmp(&share(b))
                })
                .map(|t| (t.target.clone(), t.methods[m].covered, t.n_test))
                .unwrap_or_default();
            MethodSummary {
                method,
                loglik_wins: wins,
                recall_losses: losses,
                coverage: covered as f64 / total.max(1) as f64,
                mean_width: width / total.max(1) as f64,
                coverage_without_worst: (
                    worst.0,
                    (covered - worst.1) as f64 / (total - worst.2).max(1) as f64,
                ),
                loglik_total: loglik,
            }
        })
        .collect()
}

fn fmt_recall(c: &Option<ConfusionMatrix>) -> String {
    match c {
        None => "-".into(),
        Some(c) => match c.recall() {
            Some(r) => format!("{r:.2} ({}/{})", c.true_high, c.true_high + c.false_low),
            None => "n/a (no high)".into(),
        },
    }
}

/// The report as Markdown: per target and method, then the summary.
pub fn markdown(report: &LooReport) -> String {
    let mut out = format!(
        "## Leave one surface out: {}\n\nEach surface as target, the other {} as sources; target training below {MAX_TRAIN_DEG} degrees, test at and above. lam_th = {}, seed {}. LOGLIK and KLD are sums over the test points; coverage is the share of test points inside the central 95% interval (mixture quantiles){}.\n\n",
        report.index.name(),
        report.targets.len().saturating_sub(1),
        report.lambda_threshold,
        report.seed,
        if report.index == Index::Slip {
            format!(
                "; recall is of test slip >= {Y_THRESHOLD} labelled High at p_th = {P_THRESHOLD}"
            )
        } else {
            String::new()
        }
    );
    out.push_str("| target | n train/test | method | RMSE | LOGLIK | KLD | coverage | mean 95% width | weight below lam_th | recall |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for t in &report.targets {
        for r in &t.methods {
            out.push_str(&format!(
                "| {} | {}/{} | {} | {:.4} | {:.2} | {:.2} | {:.2} | {:.4} | {:.2} | {} |\n",
                t.target,
                t.n_train,
                t.n_test,
                r.method.name(),
                r.scores.rmse,
                r.scores.loglik,
                r.scores.kld,
                r.covered as f64 / t.n_test.max(1) as f64,
                r.mean_width,
                r.dissimilar_weight,
                fmt_recall(&r.confusion)
            ));
        }
    }
    out.push_str("\n| method | LOGLIK wins over paper | recall below paper on | 95% coverage, all test points | without the worst-covered target | mean 95% width, all test points | total LOGLIK |\n|---|---|---|---|---|---|---|\n");
    for s in summarize(report) {
        out.push_str(&format!(
            "| {} | {}/{} | {} | {:.3} | {:.3} ({}) | {:.4} | {:.1} |\n",
            s.method.name(),
            s.loglik_wins,
            report.targets.len(),
            if s.recall_losses.is_empty() {
                "none".to_string()
            } else {
                s.recall_losses.join(", ")
            },
            s.coverage,
            s.coverage_without_worst.1,
            s.coverage_without_worst.0,
            s.mean_width,
            s.loglik_total
        ));
    }
    out
}

//! `travd eval`: runs the paper's evaluation protocols on a sample library
//! and writes, per evaluation, a Markdown table and a JSON file with every
//! figure's data.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use super::{CliError, read_samples, to_json};
use crate::evaluation::context::EvaluationContext;
use crate::evaluation::protocol::TargetComparisonDesign;
use crate::evaluation::{
    feature_comparison, leave_one_out, planning, reference_models, risk_classification, sampling,
    source_count, target_comparison, training_range,
};
use crate::report::figures;
use crate::samples::Index;
use travd_engine::learning::calibrated::LearningMethod;

/// Every evaluation, in the order `all` runs them.
const ALL: [&str; 6] = ["reference", "1", "2", "3", "4", "5"];

/// Arguments of `travd eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Sample library CSV.
    #[arg(long)]
    pub csv: PathBuf,
    /// Which evaluation: reference (Table 2), 1 (MS-TGPR against GPR-naive and
    /// GPR-conventional), 2 (number of sources), 3 (training slope range and
    /// lam_th), 4 (risk classification), 5 (power), or all.
    /// `loo` (not part of `all`) is leave one surface out with every
    /// learning method; `features` (not part of `all`) compares pitch alone
    /// with pitch + roll (+ roughness) by leave one surface out, on a library
    /// whose samples carry them (`data/demo/terrain.csv`). `planning` (not
    /// part of `all`) plans on 50 generated maps with travd and with Endo
    /// et al.'s planner and judges every plan's risk again. `sampling` (not
    /// part of `all`) grows each surface's samples from 5 to 40 by the
    /// sampling advisor, a uniform sweep and at random, by leave one
    /// surface out, scoring the steep slopes after each.
    #[arg(long, value_parser = ["reference", "1", "2", "3", "4", "5", "all", "loo", "features", "planning", "sampling"])]
    pub evaluation: String,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of every fit and search.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Learning method of the MS-TGPR models of evaluations 1-5 (paper, the
    /// default, as they reproduce the paper; or marginal_open, marginal,
    /// refined, stacking, pseudo_bma). `loo` always runs every method.
    #[arg(long, default_value = "paper", value_parser = super::parse_learning)]
    pub learning: LearningMethod,
    /// Kernel of the power models: linear (the paper's) or linear_se (a
    /// line and a smooth departure from it, method.md §2.1). By default
    /// the paper's for the evaluations that reproduce it (reference, 1-5)
    /// and travd's (linear_se) for `loo`, which chose it.
    #[arg(long, value_parser = super::parse_kernel)]
    pub power_kernel: Option<travd_engine::kernels::kernel::KernelKind>,
    /// When a source is fitted sparse.
    #[command(flatten)]
    pub sparse: super::SparseArgs,
}

fn write(path: &Path, text: &str) -> Result<(), CliError> {
    std::fs::write(path, text).map_err(|source| CliError::Write {
        path: path.display().to_string(),
        source,
    })
}

fn save<T: Serialize>(out: &Path, stem: &str, markdown: &str, report: &T) -> Result<(), CliError> {
    write(&out.join(format!("{stem}.md")), markdown)?;
    write(&out.join(format!("{stem}.json")), &to_json(report))
}

fn save_figure(out: &Path, name: &str, svg: Result<String, String>) -> Result<(), CliError> {
    let svg = svg.map_err(|reason| CliError::Figure {
        name: name.to_string(),
        reason,
    })?;
    write(&out.join(name), &svg)
}

/// Runs one evaluation and writes its files; returns its Markdown.
fn run_one(ctx: &EvaluationContext<'_>, which: &str, out: &Path) -> Result<String, CliError> {
    let design = TargetComparisonDesign::paper();
    let stem = format!("evaluation{which}");
    let markdown = match which {
        "reference" => {
            let r = reference_models::run(ctx)?;
            let md = reference_models::markdown(&r);
            save(out, "reference", &md, &r)?;
            save_figure(
                out,
                "reference_slip.svg",
                figures::reference(&r, Index::Slip),
            )?;
            save_figure(
                out,
                "reference_power.svg",
                figures::reference(&r, Index::Power),
            )?;
            return Ok(md);
        }
        "1" | "5" => {
            let (index, title) = if which == "5" {
                (
                    Index::Power,
                    match ctx.kernel(Index::Power) {
                        travd_engine::kernels::kernel::KernelKind::Linear => {
                            "Evaluation 5: power models with the linear kernel"
                        }
                        _ => "Evaluation 5: power models (linear + SE kernel)",
                    },
                )
            } else {
                (
                    Index::Slip,
                    "Evaluation 1: GPR-naive, GPR-conventional and MS-TGPR",
                )
            };
            ctx.progress(&format!("evaluation {which}"));
            let r = target_comparison::run(ctx, &design, index)?;
            let md = target_comparison::markdown(title, &r);
            save(out, &stem, &md, &r)?;
            save_figure(out, &format!("{stem}.svg"), figures::target_comparison(&r))?;
            md
        }
        "2" => {
            let r = source_count::run(ctx, &design)?;
            let md = source_count::markdown(&r);
            save(out, &stem, &md, &r)?;
            save_figure(out, &format!("{stem}.svg"), figures::source_count(&r))?;
            md
        }
        "features" => features(ctx, out)?,
        "planning" => {
            let r = super::eval_planning::planning(ctx.samples(), &|step| ctx.progress(step))?;
            let md = planning::markdown(&r);
            save(out, "planning", &md, &r)?;
            md
        }
        "loo" => leave_one_out_all(ctx, out)?,
        "sampling" => sampling_advice(ctx, out)?,
        "3" => {
            let r = training_range::run(ctx, &design)?;
            let md = training_range::markdown(&r);
            save(out, &stem, &md, &r)?;
            save_figure(out, &format!("{stem}.svg"), figures::training_range(&r))?;
            md
        }
        _ => {
            ctx.progress("evaluation 4");
            let r = risk_classification::run(ctx, &design, 0.6)?;
            let md = risk_classification::markdown(&r);
            save(out, &stem, &md, &r)?;
            save_figure(out, &format!("{stem}.svg"), figures::risk(&r))?;
            md
        }
    };
    Ok(markdown)
}

/// `features`: what roll and roughness add, by leave one surface out.
fn features(ctx: &EvaluationContext<'_>, out: &Path) -> Result<String, CliError> {
    let r = feature_comparison::run(ctx.samples(), ctx.seed(), Index::Slip, &|step| {
        ctx.progress(step)
    })?;
    let md = feature_comparison::markdown(&r);
    save(out, "features", &md, &r)?;
    Ok(md)
}

/// `sampling`: the sampling advisor against a sweep and random orders.
fn sampling_advice(ctx: &EvaluationContext<'_>, out: &Path) -> Result<String, CliError> {
    let r = sampling::run(ctx)?;
    let md = sampling::markdown(&r);
    save(out, "sampling", &md, &r)?;
    save_figure(out, "sampling.svg", figures::sampling(&r))?;
    Ok(md)
}

/// `loo`: leave one surface out with every method, both indices.
fn leave_one_out_all(ctx: &EvaluationContext<'_>, out: &Path) -> Result<String, CliError> {
    let reports = [Index::Slip, Index::Power]
        .into_iter()
        .map(|index| leave_one_out::run(ctx, index, 0.8))
        .collect::<Result<Vec<_>, _>>()?;
    let md: String = reports
        .iter()
        .map(leave_one_out::markdown)
        .collect::<Vec<_>>()
        .join("\n");
    save(out, "loo", &md, &reports)?;
    for report in &reports {
        let name = format!("loo_pit_{}.svg", report.index.name());
        save_figure(out, &name, figures::pit_histograms(report))?;
    }
    Ok(md)
}

/// Runs and writes.
pub fn run(args: &EvalArgs) -> Result<String, CliError> {
    let samples = read_samples(&args.csv)?;
    std::fs::create_dir_all(&args.out).map_err(|source| CliError::Write {
        path: args.out.display().to_string(),
        source,
    })?;
    // A spinner on a terminal; nothing when output is piped or in CI.
    let bar = if std::io::stderr().is_terminal() {
        let bar = ProgressBar::new_spinner();
        bar.set_style(
            ProgressStyle::with_template("{spinner} [{elapsed}] {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        bar.enable_steady_tick(std::time::Duration::from_millis(120));
        bar
    } else {
        ProgressBar::hidden()
    };
    let ctx = EvaluationContext::new(&samples, args.seed)
        .with_learning(args.learning)
        .with_power_kernel(args.power_kernel.unwrap_or_else(|| {
            if args.evaluation == "loo" {
                Index::Power.default_kernel()
            } else {
                Index::Power.paper_kernel()
            }
        }))
        .with_sparse(args.sparse.options())
        .with_progress(|step| bar.set_message(step.to_string()));
    let which: Vec<&str> = if args.evaluation == "all" {
        ALL.to_vec()
    } else {
        vec![args.evaluation.as_str()]
    };
    let mut markdown = String::new();
    for w in which {
        markdown.push_str(&run_one(&ctx, w, &args.out)?);
        markdown.push('\n');
    }
    bar.finish_and_clear();
    Ok(markdown)
}

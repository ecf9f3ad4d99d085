//! `travd eval`: runs the paper's evaluation protocols on a sample library
//! and writes a Markdown table and a JSON file per evaluation.

use std::path::{Path, PathBuf};

use clap::Args;

use super::{CliError, read_samples, to_json};
use crate::evaluation::protocol::TargetComparisonDesign;
use crate::evaluation::{risk_classification, target_comparison};
use crate::samples::Index;

/// Arguments of `travd eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Sample library CSV.
    #[arg(long)]
    pub csv: PathBuf,
    /// Which evaluation: 1 (slip: MS-TGPR against GPR-naive and
    /// GPR-conventional), 4 (risk classification against p_th) or 5 (the
    /// comparison of 1 for power, linear kernel). The paper's evaluations 2
    /// and 3 are not built yet.
    #[arg(long, value_parser = ["1", "4", "5"])]
    pub evaluation: String,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of every fit and search.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

fn write(path: &Path, text: &str) -> Result<(), CliError> {
    std::fs::write(path, text).map_err(|source| CliError::Write {
        path: path.display().to_string(),
        source,
    })
}

fn create_dir(path: &Path) -> Result<(), CliError> {
    std::fs::create_dir_all(path).map_err(|source| CliError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// Runs and writes.
pub fn run(args: &EvalArgs) -> Result<String, CliError> {
    if args.evaluation == "4" {
        let samples = read_samples(&args.csv)?;
        create_dir(&args.out)?;
        let report =
            risk_classification::run(&samples, &TargetComparisonDesign::paper(), 0.6, args.seed)?;
        let markdown = risk_classification::markdown(&report);
        write(&args.out.join("evaluation4.md"), &markdown)?;
        write(&args.out.join("evaluation4.json"), &to_json(&report))?;
        return Ok(markdown);
    }
    let (index, title) = match args.evaluation.as_str() {
        "5" => (
            Index::Power,
            "Evaluation 5: power models with the linear kernel",
        ),
        _ => (
            Index::Slip,
            "Evaluation 1: GPR-naive, GPR-conventional and MS-TGPR",
        ),
    };
    let samples = read_samples(&args.csv)?;
    create_dir(&args.out)?;
    let report =
        target_comparison::run(&samples, &TargetComparisonDesign::paper(), index, args.seed)?;
    let markdown = target_comparison::markdown(title, &report);
    let stem = format!("evaluation{}", args.evaluation);
    write(&args.out.join(format!("{stem}.md")), &markdown)?;
    write(&args.out.join(format!("{stem}.json")), &to_json(&report))?;
    Ok(markdown)
}

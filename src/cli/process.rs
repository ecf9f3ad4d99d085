//! `travd process`: a raw rover log and a vehicle profile in, samples out.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Args;

use super::CliError;
use crate::processing::{DEFAULT_WINDOW_S, VehicleProfile, parse_log, process};
use crate::samples::csv::write_samples;

/// Arguments of `travd process`.
#[derive(Debug, Args)]
pub struct ProcessArgs {
    /// The log: JSON lines, one record per message (README: "Raw logs").
    #[arg(long)]
    pub log: PathBuf,
    /// The vehicle profile (TOML).
    #[arg(long)]
    pub vehicle: PathBuf,
    /// Surface label of the samples.
    #[arg(long)]
    pub domain: String,
    /// Where to write the samples (CSV).
    #[arg(long)]
    pub out: PathBuf,
    /// Window length (s).
    #[arg(long, default_value_t = DEFAULT_WINDOW_S)]
    pub dt: f64,
}

fn read(path: &Path) -> Result<String, CliError> {
    std::fs::read_to_string(path).map_err(|source| CliError::Read {
        path: path.display().to_string(),
        source,
    })
}

/// Processes and writes; prints what was made and what was skipped, why.
pub fn run(args: &ProcessArgs) -> Result<String, CliError> {
    crate::domain::DomainName::parse("--domain", &args.domain)
        .map_err(|e| CliError::Usage(e.to_string()))?;
    let profile = VehicleProfile::from_toml(&read(&args.vehicle)?)?;
    let records = parse_log(&read(&args.log)?)?;
    let (samples, report) = process(records, &profile, &args.domain, args.dt)?;
    std::fs::write(&args.out, write_samples(&samples)).map_err(|source| CliError::Write {
        path: args.out.display().to_string(),
        source,
    })?;
    let mut out = format!(
        "{} windows of {} s: {} samples written to {}",
        report.windows,
        args.dt,
        report.samples,
        args.out.display()
    );
    for (reason, n) in &report.skipped {
        let _ = write!(out, "\nskipped {n}: {reason}");
    }
    Ok(out)
}

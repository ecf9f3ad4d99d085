//! `travd process`: a raw rover log and a vehicle profile in, samples out.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Args;

use super::CliError;
use crate::domain::SampleTime;
use crate::processing::{DEFAULT_WINDOW_S, VehicleProfile, parse_log, process};
use crate::samples::csv::write_samples;

/// Arguments of `travd process`.
#[derive(Debug, Args)]
pub struct ProcessArgs {
    /// The log: JSON lines, one record per message (docs/data-formats.md, "Raw logs").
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
    /// When the log's time 0 was, RFC 3339 or Unix seconds: for a log whose
    /// `t` counts seconds from its own start. Without it, `t` must be Unix
    /// seconds (a log whose times fall before 2000 is refused).
    #[arg(long, value_name = "TIME")]
    pub start_time: Option<String>,
}

/// 2000-01-01T00:00:00Z in Unix seconds: a record time before it is a
/// log's own clock, not a date (no rover log is older).
const YEAR_2000_UNIX_S: f64 = 946_684_800.0;

/// `--start-time` as Unix seconds.
fn start_seconds(text: &str) -> Result<f64, CliError> {
    SampleTime::parse("--start-time", text)
        .map(|time| time.unix_seconds())
        .map_err(|e| CliError::Usage(e.to_string()))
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
    let mut records = parse_log(&read(&args.log)?)?;
    if let Some(start) = &args.start_time {
        let start = start_seconds(start)?;
        records = records.into_iter().map(|r| r.shifted(start)).collect();
    }
    if let Some(first) = records.iter().map(|r| r.time()).reduce(f64::min)
        && first < YEAR_2000_UNIX_S
    {
        return Err(CliError::Usage(format!(
            "the log's times begin at {first} s, before 2000: they count from the log's own \
             start, so the samples would be dated 1970; give the time of its t = 0 with \
             --start-time (RFC 3339 or Unix seconds)"
        )));
    }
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

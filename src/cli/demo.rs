//! `travd demo-data`: writes the synthetic demo library and its parameters.

use std::path::PathBuf;

use clap::Args;

use super::CliError;
use crate::demo::{DemoParameters, TerrainEffects, generate};
use crate::samples::csv::write_samples;

/// Arguments of `travd demo-data`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Where to write the CSV; the parameters go beside it as `<stem>.params.json`.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the generator.
    #[arg(long, default_value_t = 2026)]
    pub seed: u64,
    /// Traverses across the slope and over rough patches: each with its own
    /// roll and roughness, which add slip and power (docs/evaluation.md, "Roll and
    /// roughness"; the bundled `data/demo/terrain.csv`).
    #[arg(long)]
    pub terrain_effects: bool,
}

/// Generates and writes.
pub fn run(args: &DemoArgs) -> Result<String, CliError> {
    let mut params = DemoParameters::paper_like(args.seed);
    if args.terrain_effects {
        params.terrain = Some(TerrainEffects::demo());
    }
    let samples = generate(&params);
    let write = |path: &PathBuf, text: String| {
        std::fs::write(path, text).map_err(|source| CliError::Write {
            path: path.display().to_string(),
            source,
        })
    };
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| CliError::Write {
            path: dir.display().to_string(),
            source,
        })?;
    }
    write(&args.out, write_samples(&samples))?;
    let params_path = args.out.with_extension("params.json");
    write(&params_path, super::to_json(&params))?;
    Ok(format!(
        "wrote {} samples of {} surfaces to {} (parameters: {})",
        samples.len(),
        params.surfaces.len(),
        args.out.display(),
        params_path.display()
    ))
}

//! `travd demo-data`: writes the synthetic demo library and its
//! parameters, or the demo map.

use std::path::PathBuf;

use clap::Args;

use super::CliError;
use crate::demo::map::crater_rim;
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
    /// Write the demo map instead (a crater rim with gravel and sand
    /// patches of the demo library; the bundled `data/demo/crater_rim.json`)
    /// as the JSON `PUT /v1/maps/{name}` takes.
    #[arg(long, conflicts_with = "terrain_effects")]
    pub map: bool,
}

/// Generates and writes.
pub fn run(args: &DemoArgs) -> Result<String, CliError> {
    if args.map {
        return write_map(args);
    }
    let mut params = DemoParameters::paper_like(args.seed);
    if args.terrain_effects {
        params.terrain = Some(TerrainEffects::demo());
    }
    let samples = generate(&params);
    make_parent(&args.out)?;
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

fn write(path: &PathBuf, text: String) -> Result<(), CliError> {
    std::fs::write(path, text).map_err(|source| CliError::Write {
        path: path.display().to_string(),
        source,
    })
}

fn make_parent(path: &std::path::Path) -> Result<(), CliError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| CliError::Write {
            path: dir.display().to_string(),
            source,
        })?;
    }
    Ok(())
}

fn write_map(args: &DemoArgs) -> Result<String, CliError> {
    let map = crater_rim();
    make_parent(&args.out)?;
    // Compact: a number per line would make the file three times larger.
    // Plain finite numbers cannot fail to serialise.
    let json = serde_json::to_string(&map).unwrap_or_default();
    write(&args.out, format!("{json}\n"))?;
    Ok(format!(
        "wrote the demo map ({} x {} cells of {} m) to {}",
        map.elevation_m.len(),
        map.elevation_m.first().map_or(0, Vec::len),
        map.cell_size_m,
        args.out.display()
    ))
}

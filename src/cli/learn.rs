//! `travd learn`: an MS-TGPR model for a target domain, printed as the model
//! export plus predictions along a slope grid.

use std::fmt::Write;
use std::sync::Arc;

use clap::Args;
use serde::Serialize;

use super::{CliError, DataArgs, read_samples, to_json};
use crate::samples::selection::{Selection, domain_data};
use travd_engine::base::data::points;
use travd_engine::base::parallel::{default_threads, parallel_map};
use travd_engine::export::{ExportLabels, ModelExport};
use travd_engine::hyper::options::FitOptions;
use travd_engine::learning::reference::ReferenceGpr;
use travd_engine::learning::search::{LearningOptions, SigmaGrid, SourceModel, learn};
use travd_engine::mixture::summary::{PointSummary, summarize};

/// Arguments of `travd learn`.
#[derive(Debug, Args)]
pub struct LearnArgs {
    /// Target domain.
    #[arg(long)]
    pub target: String,
    /// Source domains, comma separated.
    #[arg(long, value_delimiter = ',', required = true)]
    pub sources: Vec<String>,
    /// Target training set: target samples with pitch below this (degrees).
    #[arg(long)]
    pub train_max_slope: f64,
    /// lam_th: sources below it get weight 0.
    #[arg(long, default_value_t = 0.8, allow_negative_numbers = true)]
    pub lambda_threshold: f64,
    /// Slope grid for predictions, start:end:step (degrees, end included).
    #[arg(long, default_value = "0:30:0.5")]
    pub predict: String,
    /// y_th of the risk probability.
    #[arg(long, default_value_t = 0.6, allow_negative_numbers = true)]
    pub y_threshold: f64,
    /// Random lambda vectors tried.
    #[arg(long, default_value_t = 200)]
    pub candidates: usize,
    /// sigma_T grid size.
    #[arg(long, default_value_t = 12)]
    pub sigma_points: usize,
    /// CV folds.
    #[arg(long, default_value_t = 5)]
    pub folds: usize,
    /// How lambda, sigma_T and the weights are learned: marginal_open (the
    /// default, see docs/evaluation.md), marginal, paper (random search, softmax
    /// weights), refined, stacking or pseudo_bma.
    #[arg(long, default_value = "marginal_open", value_parser = super::parse_learning)]
    pub learning: travd_engine::learning::calibrated::LearningMethod,
    /// Data options.
    #[command(flatten)]
    pub data: DataArgs,
}

#[derive(Serialize)]
struct LearnOutput {
    #[serde(flatten)]
    model: ModelExport,
    predictions: Vec<PointSummary>,
}

/// Parses `start:end:step` into the grid it names (end included).
pub fn parse_grid(spec: &str) -> Result<Vec<f64>, CliError> {
    let bad = || {
        CliError::Usage(format!(
            "--predict {spec:?}: expected start:end:step with step > 0"
        ))
    };
    let parts: Vec<f64> = spec
        .split(':')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad())?;
    let [start, end, step] = parts[..] else {
        return Err(bad());
    };
    if !(step > 0.0 && start.is_finite() && end.is_finite() && end >= start) {
        return Err(bad());
    }
    let n = ((end - start) / step + 1e-9).floor() as usize;
    if n > 100_000 {
        return Err(CliError::Usage(format!(
            "--predict {spec:?} names {n} points; at most 100000"
        )));
    }
    Ok((0..=n).map(|i| start + step * i as f64).collect())
}

/// Learns and renders.
pub fn run(args: &LearnArgs) -> Result<String, CliError> {
    let index = args.data.index()?;
    let features = args.data.features()?;
    let kind = args.data.kernel()?;
    if args.sources.iter().any(|s| s == &args.target) {
        return Err(CliError::Usage(format!(
            "the target {:?} cannot also be a source",
            args.target
        )));
    }
    let grid = parse_grid(&args.predict)?;
    if features.len() != 1 {
        return Err(CliError::Usage(
            "--predict takes a pitch grid; use a single feature (pitch_deg)".into(),
        ));
    }
    let samples = read_samples(&args.data.csv)?;
    let sources = fit_sources(args, &samples, index, &features, kind)?;
    let selection = Selection {
        max_pitch_exclusive: Some(args.train_max_slope),
        min_pitch_inclusive: None,
    };
    let target = domain_data(&samples, &args.target, index, &features, selection)?.measured;
    let options = LearningOptions {
        lambda_threshold: args.lambda_threshold,
        folds: args.folds,
        lambda_candidates: args.candidates,
        sigma_grid: SigmaGrid::Auto {
            points: args.sigma_points,
        },
        seed: args.data.seed,
        method: args.learning,
        ..Default::default()
    };
    let result = learn(&sources, &target, &options)?;
    let labels = ExportLabels {
        index: index.name().into(),
        features: args.data.features.clone(),
        lambda_threshold: args.lambda_threshold,
    };
    let pairs: Vec<(String, Arc<_>)> = sources
        .iter()
        .map(|s| (s.name.clone(), s.model.clone()))
        .collect();
    let export =
        ModelExport::from_learning(&result, &pairs, &target, &labels, args.data.with_data)?;
    let x = points(&grid.iter().map(|&g| vec![g]).collect::<Vec<_>>())?;
    let prediction = result.model.predict(x.as_ref())?;
    let predictions = summarize(&prediction, x.as_ref(), Some(args.y_threshold));
    let out = LearnOutput {
        model: export,
        predictions,
    };
    if args.data.json {
        return Ok(to_json(&out));
    }
    Ok(render(args, &out))
}

/// The reference GPR of each source (method.md §2), the sources fitted
/// side by side (each fit's restarts within its share of the cores).
fn fit_sources(
    args: &LearnArgs,
    samples: &[crate::samples::Sample],
    index: crate::samples::Index,
    features: &[crate::samples::Feature],
    kind: travd_engine::kernels::kernel::KernelKind,
) -> Result<Vec<SourceModel>, CliError> {
    let fitted = parallel_map(args.sources.iter().collect(), default_threads(), |name| {
        let data = domain_data(samples, name, index, features, Selection::all())?;
        let options = FitOptions {
            threads: default_threads(),
            ..args.data.fit_options()
        };
        let reference = ReferenceGpr::fit(name, &data.measured, &data.anchors, kind, &options)?;
        Ok::<_, CliError>(SourceModel {
            name: name.clone(),
            model: Arc::new(reference.model),
        })
    });
    fitted.into_iter().collect()
}

/// The learned model and its predictions as text for a terminal.
fn render(args: &LearnArgs, out: &LearnOutput) -> String {
    let mut s = String::new();
    let m = &out.model;
    let _ = writeln!(
        s,
        "MS-TGPR for {} ({}), {} target samples below {} deg",
        args.target, m.index, m.n_target, args.train_max_slope
    );
    let _ = writeln!(
        s,
        "sigma_T = {:.6}  CV objective = {:.4}  seed {}",
        m.sigma_t, m.objective, m.seed
    );
    let _ = writeln!(s, "{:<24} {:>8} {:>8}", "source", "lambda", "weight");
    for c in &m.components {
        let _ = writeln!(s, "{:<24} {:>8.4} {:>8.4}", c.source, c.lambda, c.weight);
    }
    let _ = writeln!(
        s,
        "{:>8} {:>10} {:>10} {:>22} {:>8}",
        "pitch", "mean", "sd", "95% interval", "p_risk"
    );
    for p in &out.predictions {
        let _ = writeln!(
            s,
            "{:>8.2} {:>10.4} {:>10.4} [{:>9.4}, {:>9.4}] {:>8.4}",
            p.x[0],
            p.mean,
            p.variance.sqrt(),
            p.interval95[0],
            p.interval95[1],
            p.p_risk.unwrap_or(f64::NAN)
        );
    }
    s
}

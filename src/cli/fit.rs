//! `travd fit`: one domain's reference GPR.

use std::fmt::Write;

use clap::Args;
use serde::Serialize;

use super::{CliError, DataArgs, read_samples, to_json};
use crate::samples::selection::{Selection, domain_data};
use travd_engine::base::data::Normalization;
use travd_engine::export::SourceDataExport;
use travd_engine::hyper::options::FitReport;
use travd_engine::kernels::kernel::{Kernel, KernelKind};
use travd_engine::learning::reference::ReferenceGpr;

/// Arguments of `travd fit`.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// Domain to fit.
    #[arg(long)]
    pub domain: String,
    /// Data options.
    #[command(flatten)]
    pub data: DataArgs,
}

#[derive(Serialize)]
struct FitOutput {
    domain: String,
    index: String,
    kernel: KernelKind,
    features: Vec<String>,
    hyperparameters: Kernel,
    normalization: Normalization,
    noise_variance: f64,
    log_marginal_likelihood: f64,
    n_measured: usize,
    n_anchors: usize,
    fit: FitReport,
    #[serde(skip_serializing_if = "Option::is_none")]
    training_data: Option<SourceDataExport>,
}

/// Fits and renders.
pub fn run(args: &FitArgs) -> Result<String, CliError> {
    let index = args.data.index()?;
    let features = args.data.features()?;
    let kind = args.data.kernel()?;
    let samples = read_samples(&args.data.csv)?;
    let data = domain_data(&samples, &args.domain, index, &features, Selection::all())?;
    let reference = ReferenceGpr::fit(
        &args.domain,
        &data.measured,
        &data.anchors,
        kind,
        &args.data.fit_options(),
    )?;
    let model = &reference.model;
    let out = FitOutput {
        domain: args.domain.clone(),
        index: index.name().into(),
        kernel: kind,
        features: args.data.features.clone(),
        hyperparameters: model.kernel().clone(),
        normalization: model.normalization(),
        noise_variance: model.noise_variance(),
        log_marginal_likelihood: model.log_marginal_likelihood(),
        n_measured: data.measured.len(),
        n_anchors: data.anchors.len(),
        fit: reference.report.clone(),
        training_data: args.data.with_data.then(|| SourceDataExport::of(model)),
    };
    if args.data.json {
        return Ok(to_json(&out));
    }
    Ok(render(&out))
}

/// The fit as text for a terminal.
fn render(out: &FitOutput) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "reference GPR of {} ({}), {:?} kernel",
        out.domain, out.index, out.kernel
    );
    let _ = writeln!(
        s,
        "samples: {} measured + {} anchors",
        out.n_measured, out.n_anchors
    );
    match &out.hyperparameters {
        Kernel::SquaredExponential(k) => {
            let _ = writeln!(s, "a1 = {:.6}  a2 = {:?}", k.a1, k.a2);
        }
        Kernel::Linear(k) => {
            let _ = writeln!(s, "a3 = {:.6}  a4 = {:.6e}", k.a3, k.a4);
        }
        Kernel::LinearSe(k) => {
            let _ = writeln!(
                s,
                "a3 = {:.6}  a4 = {:.6e}  a1 = {:.6}  a2 = {:?}",
                k.a3, k.a4, k.a1, k.a2
            );
        }
    }
    let _ = writeln!(
        s,
        "noise variance (normalised) = {:.6e}",
        out.noise_variance
    );
    let _ = writeln!(
        s,
        "normalisation: mean {:.6} std {:.6}",
        out.normalization.mean, out.normalization.std
    );
    let _ = writeln!(
        s,
        "log marginal likelihood = {:.6} ({} starts, seed {})",
        out.log_marginal_likelihood, out.fit.starts, out.fit.seed
    );
    if let Some(basis) = out.fit.basis_size {
        let _ = writeln!(
            s,
            "sparse (VFE bound above), {basis} basis functions, jitter {:.3e}",
            out.fit.jitter
        );
    }
    match &out.training_data {
        Some(SourceDataExport::Exact(d)) => {
            let _ = writeln!(s, "training data (x, y, anchor):");
            for (i, (x, y)) in d.x.iter().zip(&d.y).enumerate() {
                let a = d.anchor.get(i).copied().unwrap_or(false);
                let _ = writeln!(s, "  {x:?} {y} {}", if a { "anchor" } else { "" });
            }
        }
        Some(SourceDataExport::Sparse(sp)) => {
            let _ = writeln!(s, "inducing inputs ({} samples summarised):", sp.n);
            for u in &sp.inducing {
                let _ = writeln!(s, "  {u:?}");
            }
        }
        None => {}
    }
    s
}

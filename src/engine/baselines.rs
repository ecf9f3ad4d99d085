//! The paper's baselines (method.md §7): GPR-naive (target training data
//! alone) and GPR-conventional (target training data plus a visually
//! similar source's data on slopes steeper than the target data).

use super::data::Dataset;
use super::error::{EngineError, Result};
use super::fit::{FitOptions, fit_gpr};
use super::gpr::GpModel;
use super::kernel::KernelKind;

/// GPR-naive: a GPR fitted on the target training data alone.
pub fn gpr_naive(target: &Dataset, kind: KernelKind, options: &FitOptions) -> Result<GpModel> {
    Ok(fit_gpr(target.clone(), kind, options)?.0)
}

/// GPR-conventional: target training data plus the rows of `similar_source`
/// whose first feature (pitch) is at least `min_pitch` (the slopes the
/// target data does not cover).
pub fn gpr_conventional(
    target: &Dataset,
    similar_source: &Dataset,
    min_pitch: f64,
    kind: KernelKind,
    options: &FitOptions,
) -> Result<GpModel> {
    if similar_source.dim() != target.dim() {
        return Err(EngineError::DimensionMismatch {
            what: "source feature vector",
            expected: target.dim(),
            got: similar_source.dim(),
        });
    }
    let steeper: Vec<usize> = (0..similar_source.len())
        .filter(|&i| similar_source.x()[(i, 0)] >= min_pitch && !similar_source.artificial()[i])
        .collect();
    let data = if steeper.is_empty() {
        target.clone()
    } else {
        target.concat(&similar_source.subset(&steeper)?)?
    };
    Ok(fit_gpr(data, kind, options)?.0)
}

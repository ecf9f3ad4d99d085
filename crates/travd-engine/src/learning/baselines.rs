//! The paper's baselines (method.md §7): GPR-naive (target training data
//! alone) and GPR-conventional (target training data plus a visually
//! similar source's data on slopes steeper than the target data).

use crate::base::data::Dataset;
use crate::base::error::{EngineError, Result};
use crate::gp::exact::GpModel;
use crate::hyper::fit::fit_gpr;
use crate::hyper::options::FitOptions;
use crate::kernels::kernel::KernelKind;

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

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(rows: &[f64], mid: f64) -> Dataset {
        let x: Vec<Vec<f64>> = rows.iter().map(|&p| vec![p]).collect();
        let y: Vec<f64> = rows
            .iter()
            .enumerate()
            .map(|(i, &p)| {
                1.0 / (1.0 + (-(p - mid) / 3.0f64).exp()) + 0.01 * ((i * 7 % 5) as f64 - 2.0)
            })
            .collect();
        Dataset::new(&x, &y).unwrap()
    }

    #[test]
    fn naive_uses_target_only_and_conventional_adds_steeper_source_rows() {
        let target = curve(&[0.5, 1.0, 2.0, 2.5, 3.0, 4.0, 4.5], 12.0);
        let source = curve(&[1.0, 3.0, 5.0, 8.0, 12.0, 16.0, 20.0, 24.0], 12.0);
        let options = FitOptions {
            restarts: 2,
            ..FitOptions::default()
        };
        let naive = gpr_naive(&target, KernelKind::SquaredExponential, &options).unwrap();
        assert_eq!(naive.data().unwrap().y(), target.y());
        let conventional = gpr_conventional(
            &target,
            &source,
            5.0,
            KernelKind::SquaredExponential,
            &options,
        )
        .unwrap();
        let pitches: Vec<f64> = conventional
            .data()
            .unwrap()
            .x()
            .col(0)
            .iter()
            .copied()
            .collect();
        assert_eq!(
            pitches,
            vec![
                0.5, 1.0, 2.0, 2.5, 3.0, 4.0, 4.5, 5.0, 8.0, 12.0, 16.0, 20.0, 24.0
            ]
        );
        // With the steep source data the conventional model sees the rise.
        let q = faer::Mat::from_fn(1, 1, |_, _| 20.0);
        assert!(conventional.predict(q.as_ref()).unwrap().mean[0] > 0.8);
    }
}

//! The reference GPR of a source domain (method.md §2): fitted once on the
//! domain's measured data plus its artificial anchor points, then reused
//! unchanged by every transfer model built on that source.

use serde::{Deserialize, Serialize};

use crate::base::data::Dataset;
use crate::base::error::{EngineError, Result};
use crate::gp::exact::GpModel;
use crate::hyper::fit::fit_gpr;
use crate::hyper::options::{FitOptions, FitReport};
use crate::kernels::kernel::KernelKind;

/// An artificial sample (method.md §1), e.g. slip 0 at 0 degrees or slip 1
/// where no uphill progress is expected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Anchor {
    /// Features of the anchor.
    pub x: Vec<f64>,
    /// Output value it pins.
    pub y: f64,
}

/// A fitted source-domain model.
#[derive(Debug, Clone)]
pub struct ReferenceGpr {
    /// Domain name.
    pub domain: String,
    /// The fitted GP (training set = measured samples then anchors).
    pub model: GpModel,
    /// How the fit went.
    pub report: FitReport,
}

impl ReferenceGpr {
    /// Fits the domain's reference GPR on `measured` plus `anchors`.
    pub fn fit(
        domain: &str,
        measured: &Dataset,
        anchors: &[Anchor],
        kind: KernelKind,
        options: &FitOptions,
    ) -> Result<Self> {
        let data = with_anchors(measured, anchors)?;
        let (model, report) = fit_gpr(data, kind, options)?;
        Ok(Self {
            domain: domain.to_string(),
            model,
            report,
        })
    }
}

/// `measured` followed by the anchors, which are marked artificial.
pub fn with_anchors(measured: &Dataset, anchors: &[Anchor]) -> Result<Dataset> {
    if anchors.is_empty() {
        return Ok(measured.clone());
    }
    if let Some(a) = anchors.iter().find(|a| a.x.len() != measured.dim()) {
        return Err(EngineError::DimensionMismatch {
            what: "anchor feature vector",
            expected: measured.dim(),
            got: a.x.len(),
        });
    }
    let rows: Vec<Vec<f64>> = anchors.iter().map(|a| a.x.clone()).collect();
    let y: Vec<f64> = anchors.iter().map(|a| a.y).collect();
    let anchor_set = Dataset::with_artificial(&rows, &y, &vec![true; y.len()])?;
    measured.concat(&anchor_set)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anchors_are_appended_and_marked() {
        let measured =
            Dataset::new(&[vec![5.0], vec![10.0], vec![15.0]], &[0.1, 0.3, 0.6]).unwrap();
        let anchors = [
            Anchor {
                x: vec![0.0],
                y: 0.0,
            },
            Anchor {
                x: vec![30.0],
                y: 1.0,
            },
        ];
        let d = with_anchors(&measured, &anchors).unwrap();
        assert_eq!(d.len(), 5);
        assert_eq!(d.artificial(), &[false, false, false, true, true]);
        assert_eq!(d.y()[4], 1.0);
        let bad = [Anchor {
            x: vec![0.0, 1.0],
            y: 0.0,
        }];
        assert!(matches!(
            with_anchors(&measured, &bad),
            Err(EngineError::DimensionMismatch { .. })
        ));
    }
}

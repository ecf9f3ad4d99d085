//! Where a model stands on its data (method.md §12): the box of each GP's
//! measured inputs, and per query point whether the target's own samples
//! surround it, how much of the mixture's weight rests on sources whose
//! data covers it, and whether nothing does (an extrapolation).

use faer::MatRef;
use serde::{Deserialize, Serialize};

use crate::base::data::Dataset;

/// The per-feature range `[lower_j, upper_j]` of a GP's measured inputs
/// (artificial anchors left out: they are no traverse).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputBox {
    /// Smallest measured value of each feature.
    pub lower: Vec<f64>,
    /// Largest measured value of each feature.
    pub upper: Vec<f64>,
}

impl InputBox {
    /// The box of the rows of `x` for which `keep(i)` holds; `None` when
    /// no row is kept.
    pub fn of_rows(x: MatRef<'_, f64>, keep: impl Fn(usize) -> bool) -> Option<Self> {
        let mut out: Option<Self> = None;
        for i in (0..x.nrows()).filter(|&i| keep(i)) {
            match &mut out {
                None => {
                    let row: Vec<f64> = (0..x.ncols()).map(|j| x[(i, j)]).collect();
                    out = Some(Self {
                        lower: row.clone(),
                        upper: row,
                    });
                }
                Some(b) => b.include(x, i),
            }
        }
        out
    }

    /// The box of `data`'s measured samples.
    pub fn of_measured(data: &Dataset) -> Option<Self> {
        let artificial = data.artificial();
        Self::of_rows(data.x(), |i| !artificial[i])
    }

    /// `current` grown to hold every row of `x` (the box of appended samples).
    pub fn grown(current: Option<&Self>, x: MatRef<'_, f64>) -> Option<Self> {
        let Some(current) = current else {
            return Self::of_rows(x, |_| true);
        };
        let mut b = current.clone();
        for i in 0..x.nrows() {
            b.include(x, i);
        }
        Some(b)
    }

    fn include(&mut self, x: MatRef<'_, f64>, i: usize) {
        for j in 0..x.ncols() {
            self.lower[j] = self.lower[j].min(x[(i, j)]);
            self.upper[j] = self.upper[j].max(x[(i, j)]);
        }
    }

    /// Whether row `i` of `x` lies inside the box (bounds included).
    pub fn contains_row(&self, x: MatRef<'_, f64>, i: usize) -> bool {
        self.lower.len() == x.ncols()
            && (0..x.ncols()).all(|j| self.lower[j] <= x[(i, j)] && x[(i, j)] <= self.upper[j])
    }
}

/// How far one predicted point stands from the model's data (§12).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PointSupport {
    /// Whether the point lies inside the box of the target's own samples.
    pub in_target_box: bool,
    /// The mixture weight on components that transfer (lambda > 0) from a
    /// source whose measured inputs' box holds the point, in [0, 1].
    pub supported_weight: f64,
    /// Whether neither the target's samples nor any component's source
    /// data surround the point: its answer is the models' extrapolation.
    pub extrapolated: bool,
}

/// One mixture component as support sees it: its weight, whether it
/// transfers, and its source's box (`None`: unknown, covering nothing).
#[derive(Debug, Clone, Copy)]
pub struct ComponentCover<'a> {
    /// Mixture weight.
    pub weight: f64,
    /// Whether its lambda is above 0.
    pub transfers: bool,
    /// The box of its source's measured inputs.
    pub source_box: Option<&'a InputBox>,
}

/// The support of every row of `x` (eq. 12.1-12.3 of method.md §12).
pub fn point_support(
    x: MatRef<'_, f64>,
    target_box: Option<&InputBox>,
    components: &[ComponentCover<'_>],
) -> Vec<PointSupport> {
    (0..x.nrows())
        .map(|i| {
            let covers =
                |c: &ComponentCover<'_>| c.source_box.is_some_and(|b| b.contains_row(x, i));
            let in_target_box = target_box.is_some_and(|b| b.contains_row(x, i));
            let supported_weight: f64 = components
                .iter()
                .filter(|c| c.transfers && covers(c))
                .map(|c| c.weight)
                .sum();
            PointSupport {
                in_target_box,
                supported_weight: supported_weight.clamp(0.0, 1.0),
                extrapolated: !in_target_box && !components.iter().any(covers),
            }
        })
        .collect()
}

/// The support of every row of `x` for a GP answering on its own data (a
/// source domain's reference used as a route's terrain): its box is both
/// the target's and its one component's, so a point is covered wholly or
/// is an extrapolation.
pub fn own_support(x: MatRef<'_, f64>, own_box: Option<&InputBox>) -> Vec<PointSupport> {
    let whole = ComponentCover {
        weight: 1.0,
        transfers: true,
        source_box: own_box,
    };
    point_support(x, own_box, &[whole])
}

/// The positions whose flag is set: the extrapolated points of an answer.
pub fn extrapolated_positions(flags: impl IntoIterator<Item = bool>) -> Vec<usize> {
    flags
        .into_iter()
        .enumerate()
        .filter(|(_, f)| *f)
        .map(|(i, _)| i)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    fn rows(v: &[[f64; 2]]) -> Mat<f64> {
        Mat::from_fn(v.len(), 2, |i, j| v[i][j])
    }

    #[test]
    fn a_box_holds_its_measured_rows_and_not_its_anchors() {
        let data = Dataset::with_artificial(
            &[vec![1.0, 0.0], vec![5.0, 2.0], vec![40.0, 0.0]],
            &[0.1, 0.2, 1.0],
            &[false, false, true],
        )
        .unwrap();
        let b = InputBox::of_measured(&data).unwrap();
        assert_eq!(b.lower, [1.0, 0.0]);
        assert_eq!(b.upper, [5.0, 2.0]);
        let q = rows(&[[3.0, 1.0], [5.0, 2.0], [6.0, 1.0], [3.0, -0.1]]);
        let inside: Vec<bool> = (0..4).map(|i| b.contains_row(q.as_ref(), i)).collect();
        assert_eq!(inside, [true, true, false, false]);
        let grown = InputBox::grown(Some(&b), rows(&[[7.0, -1.0]]).as_ref()).unwrap();
        assert_eq!(grown.lower, [1.0, -1.0]);
        assert_eq!(grown.upper, [7.0, 2.0]);
    }

    #[test]
    fn support_weighs_the_transferring_components_that_cover_a_point() {
        let near = InputBox {
            lower: vec![0.0, 0.0],
            upper: vec![30.0, 1.0],
        };
        let low = InputBox {
            lower: vec![0.0, 0.0],
            upper: vec![10.0, 1.0],
        };
        let target = InputBox {
            lower: vec![0.0, 0.0],
            upper: vec![5.0, 1.0],
        };
        let components = [
            ComponentCover {
                weight: 0.5,
                transfers: true,
                source_box: Some(&near),
            },
            ComponentCover {
                weight: 0.3,
                transfers: true,
                source_box: Some(&low),
            },
            // lambda = 0: the target alone, whatever its source covers.
            ComponentCover {
                weight: 0.2,
                transfers: false,
                source_box: Some(&low),
            },
        ];
        let q = rows(&[[3.0, 0.5], [18.0, 0.5], [60.0, 0.5]]);
        let s = point_support(q.as_ref(), Some(&target), &components);
        assert!(s[0].in_target_box && !s[0].extrapolated);
        assert!((s[0].supported_weight - 0.8).abs() < 1e-15);
        assert!(!s[1].in_target_box && !s[1].extrapolated);
        assert_eq!(s[1].supported_weight, 0.5);
        assert!(s[2].extrapolated);
        assert_eq!(s[2].supported_weight, 0.0);
        assert_eq!(
            extrapolated_positions(s.iter().map(|p| p.extrapolated)),
            [2]
        );
    }

    #[test]
    fn a_gp_on_its_own_data_covers_a_point_wholly_or_not_at_all() {
        let own = InputBox {
            lower: vec![0.0, 0.0],
            upper: vec![30.0, 1.0],
        };
        let q = rows(&[[18.0, 0.5], [45.0, 0.5]]);
        let s = own_support(q.as_ref(), Some(&own));
        assert_eq!(
            s[0],
            PointSupport {
                in_target_box: true,
                supported_weight: 1.0,
                extrapolated: false
            }
        );
        assert_eq!(
            s[1],
            PointSupport {
                in_target_box: false,
                supported_weight: 0.0,
                extrapolated: true
            }
        );
        // No box known: nothing is covered.
        assert!(own_support(q.as_ref(), None).iter().all(|p| p.extrapolated));
    }
}

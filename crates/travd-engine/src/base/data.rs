//! Training sets as the engine sees them: validated inputs (one row per
//! sample, one column per feature) and one output per sample, with the
//! artificial anchor points of method.md §1 marked.

use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::base::error::{EngineError, Result, ensure_finite};

/// A validated regression data set: finite, non-empty, consistent sizes.
/// A sample repeated exactly is two observations, as the noise model
/// (method.md §2) has it; retried batches are kept out by idempotency keys
/// before they reach a data set.
#[derive(Debug, Clone)]
pub struct Dataset {
    x: Mat<f64>,
    y: Vec<f64>,
    artificial: Vec<bool>,
}

impl Dataset {
    /// Builds a data set from rows of features and their outputs; every
    /// sample is measured (none artificial).
    pub fn new(rows: &[Vec<f64>], y: &[f64]) -> Result<Self> {
        Self::with_artificial(rows, y, &vec![false; y.len()])
    }

    /// Builds a data set whose samples may be marked as artificial anchors.
    pub fn with_artificial(rows: &[Vec<f64>], y: &[f64], artificial: &[bool]) -> Result<Self> {
        if rows.is_empty() {
            return Err(EngineError::Empty { what: "data set" });
        }
        if rows.len() != y.len() {
            return Err(EngineError::DimensionMismatch {
                what: "number of outputs",
                expected: rows.len(),
                got: y.len(),
            });
        }
        if artificial.len() != y.len() {
            return Err(EngineError::DimensionMismatch {
                what: "number of artificial flags",
                expected: y.len(),
                got: artificial.len(),
            });
        }
        let d = rows[0].len();
        if d == 0 {
            return Err(EngineError::Empty {
                what: "feature vector",
            });
        }
        for row in rows {
            if row.len() != d {
                return Err(EngineError::DimensionMismatch {
                    what: "feature vector",
                    expected: d,
                    got: row.len(),
                });
            }
        }
        let flat: Vec<f64> = rows.iter().flatten().copied().collect();
        ensure_finite("inputs", &flat)?;
        ensure_finite("outputs", y)?;
        let x = Mat::from_fn(rows.len(), d, |i, j| rows[i][j]);
        let data = Self {
            x,
            y: y.to_vec(),
            artificial: artificial.to_vec(),
        };
        Ok(data)
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// Whether there are no samples (never true for a validated set).
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// Number of features d.
    pub fn dim(&self) -> usize {
        self.x.ncols()
    }

    /// Inputs, n x d.
    pub fn x(&self) -> MatRef<'_, f64> {
        self.x.as_ref()
    }

    /// Outputs in physical units.
    pub fn y(&self) -> &[f64] {
        &self.y
    }

    /// Which samples are artificial anchors.
    pub fn artificial(&self) -> &[bool] {
        &self.artificial
    }

    /// Features of sample i.
    pub fn row(&self, i: usize) -> Vec<f64> {
        (0..self.dim()).map(|j| self.x[(i, j)]).collect()
    }

    /// All feature rows.
    pub fn rows(&self) -> Vec<Vec<f64>> {
        (0..self.len()).map(|i| self.row(i)).collect()
    }

    /// The samples at the given indices, in that order.
    pub fn subset(&self, idx: &[usize]) -> Result<Self> {
        let rows: Vec<Vec<f64>> = idx.iter().map(|&i| self.row(i)).collect();
        let y: Vec<f64> = idx.iter().map(|&i| self.y[i]).collect();
        let a: Vec<bool> = idx.iter().map(|&i| self.artificial[i]).collect();
        Self::with_artificial(&rows, &y, &a)
    }

    /// This set followed by `other`'s samples.
    pub fn concat(&self, other: &Self) -> Result<Self> {
        let mut rows = self.rows();
        rows.extend(other.rows());
        let mut y = self.y.clone();
        y.extend_from_slice(&other.y);
        let mut a = self.artificial.clone();
        a.extend_from_slice(&other.artificial);
        Self::with_artificial(&rows, &y, &a)
    }
}

/// Output normalisation `y~ = (y - mean) / std` (method.md §2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// Mean of the training outputs.
    pub mean: f64,
    /// Population standard deviation of the training outputs.
    pub std: f64,
}

impl Normalization {
    /// Mean and population standard deviation of `y`; refuses constant outputs.
    pub fn of(y: &[f64], what: &'static str) -> Result<Self> {
        if y.is_empty() {
            return Err(EngineError::Empty { what });
        }
        let n = y.len() as f64;
        let mean = y.iter().sum::<f64>() / n;
        let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        let std = var.sqrt();
        if std.is_nan() || std <= 1e-12 * (1.0 + mean.abs()) {
            return Err(EngineError::ZeroVariance { what });
        }
        Ok(Self { mean, std })
    }

    /// Checks a normalisation read from outside.
    pub fn validate(&self) -> Result<()> {
        if !(self.mean.is_finite() && self.std.is_finite() && self.std > 0.0) {
            return Err(EngineError::InvalidParameter {
                name: "normalization",
                reason: format!("mean {} std {} (std must be positive)", self.mean, self.std),
            });
        }
        Ok(())
    }

    /// Physical to normalised units.
    pub fn forward(&self, y: f64) -> f64 {
        (y - self.mean) / self.std
    }

    /// Normalised to physical units.
    pub fn back(&self, y: f64) -> f64 {
        y * self.std + self.mean
    }

    /// Normalised variance to physical units.
    pub fn back_variance(&self, v: f64) -> f64 {
        v * self.std * self.std
    }
}

/// Checks that a matrix of query points has `d` columns and finite entries.
pub fn validate_queries(x: MatRef<'_, f64>, d: usize) -> Result<()> {
    if x.nrows() == 0 {
        return Err(EngineError::Empty {
            what: "query points",
        });
    }
    if x.ncols() != d {
        return Err(EngineError::DimensionMismatch {
            what: "query feature vector",
            expected: d,
            got: x.ncols(),
        });
    }
    for i in 0..x.nrows() {
        for j in 0..d {
            if !x[(i, j)].is_finite() {
                return Err(EngineError::NonFinite {
                    what: "query points",
                    index: i,
                });
            }
        }
    }
    Ok(())
}

/// Query points as a matrix from rows.
pub fn points(rows: &[Vec<f64>]) -> Result<Mat<f64>> {
    if rows.is_empty() {
        return Err(EngineError::Empty {
            what: "query points",
        });
    }
    let d = rows[0].len();
    if let Some(bad) = rows.iter().find(|r| r.len() != d) {
        return Err(EngineError::DimensionMismatch {
            what: "query feature vector",
            expected: d,
            got: bad.len(),
        });
    }
    let m = Mat::from_fn(rows.len(), d, |i, j| rows[i][j]);
    validate_queries(m.as_ref(), d)?;
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_bad_sets() {
        assert!(matches!(
            Dataset::new(&[], &[]),
            Err(EngineError::Empty { .. })
        ));
        assert!(matches!(
            Dataset::new(&[vec![1.0], vec![2.0]], &[1.0]),
            Err(EngineError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            Dataset::new(&[vec![1.0], vec![2.0, 3.0]], &[1.0, 2.0]),
            Err(EngineError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            Dataset::new(&[vec![f64::NAN]], &[1.0]),
            Err(EngineError::NonFinite {
                what: "inputs",
                index: 0
            })
        ));
        assert!(matches!(
            Dataset::new(&[vec![1.0], vec![2.0]], &[1.0, f64::INFINITY]),
            Err(EngineError::NonFinite {
                what: "outputs",
                index: 1
            })
        ));
        // The same sample twice: two observations, both kept.
        let twice = Dataset::new(&[vec![1.0], vec![2.0], vec![1.0]], &[0.5, 0.2, 0.5]).unwrap();
        assert_eq!(twice.len(), 3);
        // Same input, different output: two honest noisy measurements.
        assert!(Dataset::new(&[vec![1.0], vec![1.0]], &[0.5, 0.6]).is_ok());
    }

    #[test]
    fn normalisation_round_trips_and_refuses_constants() {
        let n = Normalization::of(&[1.0, 2.0, 3.0, 4.0], "y").unwrap();
        assert_eq!(n.mean, 2.5);
        assert!((n.std - 1.25f64.sqrt()).abs() < 1e-15);
        assert!((n.back(n.forward(3.7)) - 3.7).abs() < 1e-15);
        assert!(matches!(
            Normalization::of(&[0.3, 0.3], "y"),
            Err(EngineError::ZeroVariance { .. })
        ));
    }
}

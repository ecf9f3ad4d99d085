//! The k folds of the cross-validation (method.md §5): the j-th target
//! sample in arrival order is in fold `j mod k`.

use crate::base::error::{EngineError, Result};

/// Fold of the j-th target point in arrival order: `j mod k` (§5).
pub fn fold_of(j: usize, k: usize) -> usize {
    j % k
}

/// Number of folds actually used for `n` points: k, or leave-one-out when
/// there are fewer points than folds.
pub fn effective_folds(n: usize, k: usize) -> Result<usize> {
    if n < 2 {
        return Err(EngineError::InvalidParameter {
            name: "target training set",
            reason: format!("cross-validation needs at least 2 target samples, got {n}"),
        });
    }
    if k < 2 {
        return Err(EngineError::InvalidParameter {
            name: "folds",
            reason: format!("need at least 2 folds, got {k}"),
        });
    }
    Ok(k.min(n))
}

/// Training and held-out indices of fold `f`.
pub fn split(n: usize, k: usize, f: usize) -> (Vec<usize>, Vec<usize>) {
    (0..n).partition(|&j| fold_of(j, k) != f)
}

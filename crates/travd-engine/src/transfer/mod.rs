//! Transfer GPR (method.md §3, §5): one source's prior for the target, its
//! family in lambda, and the cross-validation densities that choose lambda.

pub mod basis_form;
pub mod cv;
#[cfg(any(test, feature = "testing"))]
pub mod direct;
pub mod folds;
pub mod lambda_family;
pub mod low_rank_cv;
pub mod prior;

//! Choosing lambda, sigma_T and the weights (method.md §5, §10), and the
//! references and baselines the evaluation compares against.

pub mod baselines;
pub mod calibrated;
pub mod reference;
pub mod search;
pub mod sigma_search;

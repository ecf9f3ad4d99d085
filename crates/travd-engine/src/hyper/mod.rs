//! Fitting a GP's hyperparameters (method.md §2, §9.3): the options, the
//! exact fit and the sparse one.

pub mod fit;
pub mod options;
pub mod sparse;

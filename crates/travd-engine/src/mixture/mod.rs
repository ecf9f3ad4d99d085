//! MS-TGPR (method.md §4): the Gaussian mixture over sources, its point and
//! joint queries, summaries and risk.

pub mod gaussian_mixture;
pub mod joint_mixture;
pub mod mstgpr;
pub mod query;
pub mod risk;
pub mod summary;

//! One GP conditioned on its data: exact or sparse (method.md §2, §9), its
//! noise growth (§10.2) and its joint Gaussian at several points (§11.1).

pub mod exact;
pub mod joint;
pub mod noise_growth;
pub mod sparse;

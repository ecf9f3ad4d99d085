//! The numerical core of travd: GP regression, transfer GPR and MS-TGPR
//! learning, risk and metrics, exactly as `docs/method.md`
//! specifies. Pure: no I/O, no async, no knowledge of transport or storage.

pub mod baselines;
pub mod calibrated;
pub mod cv;
pub mod data;
pub mod error;
pub mod export;
pub mod fit;
pub mod gpr;
pub mod joint;
pub mod kernel;
pub mod lambda_family;
pub mod learning;
pub mod linalg;
pub mod linear_se;
pub mod metrics;
pub mod mixture;
pub mod mstgpr;
pub mod noise_growth;
pub mod normal;
pub mod optimize;
pub mod point_basis;
pub mod query;
pub mod reference;
pub mod risk;
pub mod rng;
pub mod route;
pub mod simd;
pub mod sparse;
pub mod sparse_fit;
pub mod summary;
pub mod support;
pub mod transfer;
pub mod transfer_direct;

pub use data::{Dataset, Normalization};
pub use error::{EngineError, Result};
pub use kernel::{Kernel, KernelKind};

//! The numerical core of travd: GP regression, transfer GPR and MS-TGPR
//! learning, risk and metrics, exactly as `docs/method.md` specifies. Pure:
//! no I/O, no async, no knowledge of transport or storage, which this
//! crate's dependencies enforce.
//!
//! The folders are layers, each importing only those listed before it:
//! [`base`] (errors, data, linear algebra, the normal law, random numbers,
//! SIMD, optimisation, threads), [`kernels`], [`gp`] (exact and sparse GPs,
//! noise growth, the joint Gaussian), [`hyper`] (fitting hyperparameters),
//! [`transfer`] (the transfer prior, its lambda family and cross-validation),
//! [`mixture`] (MS-TGPR, its queries, summaries and risk), [`learning`]
//! (choosing lambda and sigma_T, references and baselines), then
//! [`metrics`], [`export`], [`route`], [`planning`] and [`advice`].

#![warn(clippy::too_many_lines)]

pub mod advice;
pub mod base;
pub mod export;
pub mod gp;
pub mod hyper;
pub mod kernels;
pub mod learning;
pub mod metrics;
pub mod mixture;
pub mod planning;
pub mod route;
pub mod transfer;

pub use base::data::{Dataset, Normalization};
pub use base::error::{EngineError, Result};
pub use kernels::kernel::{Kernel, KernelKind};

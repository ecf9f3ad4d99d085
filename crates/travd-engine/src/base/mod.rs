//! What every layer above builds on: errors, data, linear algebra, the
//! normal law, random numbers, SIMD, optimisation, threads, cancellation and
//! the inputs' support.

pub mod cancel;
pub mod data;
pub mod error;
pub mod linalg;
pub mod normal;
pub mod optimize;
pub mod parallel;
pub mod rng;
pub mod simd;
pub mod support;

//! Covariance functions (method.md §2): squared-exponential ARD, linear,
//! their sum, and the point basis the query loops evaluate them through.

pub mod covariance;
pub mod kernel;
pub mod linear;
pub mod linear_se;
pub mod point_basis;
pub mod squared_exponential;

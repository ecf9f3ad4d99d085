//! Route planning on an elevation grid within a risk budget (method.md
//! §13): the grid's edges, their surrogate prices, the cheapest path under
//! a risk weight, and the search over that weight judged by the route's
//! joint predictive.

pub mod budget;
pub mod grid;
pub mod search;

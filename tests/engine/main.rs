//! Engine integration tests: the identities of method.md §8, reference
//! values from scikit-learn, learning, export and bad input.

mod helpers;

mod bad_input;
mod beyond_support;
mod export;
mod learning;
mod properties;
mod repeated;
mod sklearn_reference;
mod sparse;
mod transfer_identities;
mod warm_start;

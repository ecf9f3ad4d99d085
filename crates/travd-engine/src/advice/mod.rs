//! Where to sample next (method.md §14): each candidate input scored by
//! what one observation there would teach the model, from the joint
//! predictive over the candidates and the inputs the mission cares about,
//! without refitting anything per candidate.

pub mod information;
pub mod suggest;

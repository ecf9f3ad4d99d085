//! Figures of the evaluations, drawn as SVG text with plotters. Pure: each
//! function returns the SVG document; the CLI writes the files.

pub mod chart;
pub mod figures;

//! An elevation grid and the edges of its 8-connected graph (method.md
//! §13.1): each edge's length and its pitch along the heading it runs.

use crate::base::error::{EngineError, Result};

/// A cell of a grid: row 0 is the map's top (north) row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Cell {
    /// Row, from the top.
    pub row: usize,
    /// Column, from the left.
    pub col: usize,
}

/// The eight headings as (row step, column step), clockwise from north.
pub const HEADINGS: [(isize, isize); 8] = [
    (-1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
];

/// One move between neighbouring cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    /// Where it starts.
    pub from: Cell,
    /// Where it ends.
    pub to: Cell,
    /// Index into [`HEADINGS`].
    pub heading: usize,
    /// Horizontal length (m): the cell size, or its diagonal.
    pub length_m: f64,
    /// Pitch along the heading (degrees): negative is a descent.
    pub pitch_deg: f64,
}

impl Edge {
    /// The distance driven on the ground (m): the slope's length, not the
    /// horizontal one.
    pub fn ground_length_m(&self) -> f64 {
        self.length_m / self.pitch_deg.to_radians().cos()
    }
}

/// Elevations on a square grid, row by row from the top.
#[derive(Debug, Clone, PartialEq)]
pub struct ElevationGrid {
    rows: usize,
    cols: usize,
    cell_m: f64,
    elevation_m: Vec<f64>,
}

impl ElevationGrid {
    /// A grid of `rows x cols` cells of side `cell_m`; `elevation_m` holds
    /// `rows * cols` finite heights, row by row.
    pub fn new(rows: usize, cols: usize, cell_m: f64, elevation_m: Vec<f64>) -> Result<Self> {
        if rows == 0 || cols == 0 || rows.checked_mul(cols) != Some(elevation_m.len()) {
            return Err(EngineError::DimensionMismatch {
                what: "elevations (rows x columns)",
                expected: rows.saturating_mul(cols),
                got: elevation_m.len(),
            });
        }
        if !(cell_m.is_finite() && cell_m > 0.0) {
            return Err(EngineError::InvalidParameter {
                name: "cell_m",
                reason: format!("must be positive, got {cell_m}"),
            });
        }
        if let Some(i) = elevation_m.iter().position(|z| !z.is_finite()) {
            return Err(EngineError::InvalidParameter {
                name: "elevation_m",
                reason: format!("cell {i} is not a finite height"),
            });
        }
        Ok(Self {
            rows,
            cols,
            cell_m,
            elevation_m,
        })
    }

    /// Rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Cell side (m).
    pub fn cell_m(&self) -> f64 {
        self.cell_m
    }

    /// The cell's position in row-major order.
    pub fn index(&self, cell: Cell) -> usize {
        cell.row * self.cols + cell.col
    }

    /// Whether `cell` lies on the grid.
    pub fn contains(&self, cell: Cell) -> bool {
        cell.row < self.rows && cell.col < self.cols
    }

    /// Height of `cell` (m).
    pub fn elevation(&self, cell: Cell) -> f64 {
        self.elevation_m[self.index(cell)]
    }

    /// The edge leaving `from` along `heading`, if its end is on the grid.
    pub fn edge(&self, from: Cell, heading: usize) -> Option<Edge> {
        let (dr, dc) = HEADINGS[heading];
        let to = Cell {
            row: from.row.checked_add_signed(dr)?,
            col: from.col.checked_add_signed(dc)?,
        };
        if !self.contains(to) {
            return None;
        }
        let length_m = if dr != 0 && dc != 0 {
            self.cell_m * std::f64::consts::SQRT_2
        } else {
            self.cell_m
        };
        let rise = self.elevation(to) - self.elevation(from);
        Some(Edge {
            from,
            to,
            heading,
            length_m,
            pitch_deg: rise.atan2(length_m).to_degrees(),
        })
    }

    /// Straight-line horizontal distance between two cells' centres (m).
    pub fn distance_m(&self, a: Cell, b: Cell) -> f64 {
        let dr = a.row.abs_diff(b.row) as f64;
        let dc = a.col.abs_diff(b.col) as f64;
        self.cell_m * dr.hypot(dc)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_edge_has_the_pitch_of_its_rise_over_its_run() {
        // A 1 m rise over one 1 m cell is 45 degrees; a diagonal run is
        // sqrt(2) long.
        let grid = ElevationGrid::new(2, 2, 1.0, vec![0.0, 1.0, 0.0, 1.0]).unwrap();
        let east = grid.edge(Cell { row: 0, col: 0 }, 2).unwrap();
        assert_eq!(east.to, Cell { row: 0, col: 1 });
        assert!((east.pitch_deg - 45.0).abs() < 1e-12);
        assert!((east.ground_length_m() - std::f64::consts::SQRT_2).abs() < 1e-12);
        let diagonal = grid.edge(Cell { row: 0, col: 0 }, 3).unwrap();
        assert!((diagonal.length_m - std::f64::consts::SQRT_2).abs() < 1e-12);
        let expected = (1.0 / std::f64::consts::SQRT_2).atan().to_degrees();
        assert!((diagonal.pitch_deg - expected).abs() < 1e-12);
        let back = grid.edge(Cell { row: 0, col: 1 }, 6).unwrap();
        assert!((back.pitch_deg + 45.0).abs() < 1e-12);
        assert_eq!(grid.edge(Cell { row: 0, col: 0 }, 0), None, "off the top");
    }

    #[test]
    fn a_grid_refuses_a_wrong_count_and_a_non_finite_height() {
        assert!(ElevationGrid::new(2, 2, 1.0, vec![0.0; 3]).is_err());
        assert!(ElevationGrid::new(1, 2, 1.0, vec![0.0, f64::NAN]).is_err());
        assert!(ElevationGrid::new(1, 1, 0.0, vec![0.0]).is_err());
    }
}

//! The cheapest path on an 8-connected grid under the additive surrogate
//! `time + mu (-ln P(safe))` per edge (method.md §13.2), by A* with an
//! admissible heuristic: the straight-line distance at the fastest time
//! per metre of any edge.

use pathfinding::prelude::astar;

use super::grid::{Cell, Edge, ElevationGrid, HEADINGS};

/// What an edge costs the surrogate: its median time and `-ln P(safe)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgePrice {
    /// Median time to drive it (s).
    pub time_s: f64,
    /// `-ln P(the edge's slip stays under the threshold)`, in nats.
    pub risk_nats: f64,
}

/// Every edge's price, or none where the edge cannot be driven (too
/// steep, certainly stuck, off the map): the layers a plan searches. Held
/// as f32 pairs (an infinite time: no edge), 8 bytes an edge, so a map of
/// 1024 x 1024 cells takes 64 MiB; the surrogate needs no more precision.
#[derive(Debug, Clone)]
pub struct PriceTable {
    prices: Vec<[f32; 2]>,
    fastest_s_per_m: f64,
}

impl PriceTable {
    /// Prices every edge of `grid` with `price`.
    pub fn build(grid: &ElevationGrid, mut price: impl FnMut(&Edge) -> Option<EdgePrice>) -> Self {
        let mut prices = Vec::with_capacity(grid.rows() * grid.cols() * HEADINGS.len());
        let mut fastest_s_per_m = f64::INFINITY;
        for row in 0..grid.rows() {
            for col in 0..grid.cols() {
                for heading in 0..HEADINGS.len() {
                    let priced = grid
                        .edge(Cell { row, col }, heading)
                        .and_then(|e| price(&e).map(|p| (e, p)))
                        .filter(|(_, p)| p.time_s.is_finite() && p.risk_nats.is_finite());
                    if let Some((e, p)) = priced {
                        // Of the time as held, so the heuristic stays below it.
                        let held = f64::from(p.time_s as f32);
                        fastest_s_per_m = fastest_s_per_m.min(held / e.length_m);
                    }
                    prices.push(priced.map_or([f32::INFINITY, 0.0], |(_, p)| {
                        [p.time_s as f32, p.risk_nats as f32]
                    }));
                }
            }
        }
        Self {
            prices,
            fastest_s_per_m,
        }
    }

    /// The price of leaving `cell` (at row-major `index`) along `heading`.
    pub fn price(&self, index: usize, heading: usize) -> Option<EdgePrice> {
        let [time_s, risk_nats] = self.prices[index * HEADINGS.len() + heading];
        time_s.is_finite().then_some(EdgePrice {
            time_s: f64::from(time_s),
            risk_nats: f64::from(risk_nats),
        })
    }

    /// How many edges can be driven.
    pub fn passable(&self) -> usize {
        self.prices.iter().filter(|p| p[0].is_finite()).count()
    }
}

/// A path from start to goal with its surrogate totals.
#[derive(Debug, Clone, PartialEq)]
pub struct GridPath {
    /// The cells in driving order, start and goal included.
    pub cells: Vec<Cell>,
    /// Sum of the edges' median times (s).
    pub time_s: f64,
    /// Sum of the edges' `-ln P(safe)`: the risk were edges independent.
    pub risk_nats: f64,
}

/// Surrogate costs are summed as integers (A* needs a total order):
/// microseconds, rounded up per edge and down in the heuristic, so the
/// heuristic stays admissible.
const UNITS_PER_S: f64 = 1e6;

/// The path from `start` to `goal` of least `time + mu risk`, or `None`
/// if no drivable path joins them.
pub fn cheapest_path(
    grid: &ElevationGrid,
    table: &PriceTable,
    start: Cell,
    goal: Cell,
    mu: f64,
) -> Option<GridPath> {
    let cost = |p: &EdgePrice| ((p.time_s + mu * p.risk_nats) * UNITS_PER_S).ceil() as u64;
    let heuristic = |c: &Cell| {
        let fastest = if table.fastest_s_per_m.is_finite() {
            table.fastest_s_per_m
        } else {
            0.0
        };
        (grid.distance_m(*c, goal) * fastest * UNITS_PER_S).floor() as u64
    };
    // An iterator, not a list: no allocation per cell expanded.
    let successors = |c: &Cell| {
        let (c, index) = (*c, grid.index(*c));
        (0..HEADINGS.len()).filter_map(move |h| {
            let price = table.price(index, h)?;
            let edge = grid.edge(c, h)?;
            Some((edge.to, cost(&price)))
        })
    };
    let (cells, _) = astar(&start, successors, heuristic, |c| *c == goal)?;
    let (mut time_s, mut risk_nats) = (0.0, 0.0);
    for pair in cells.windows(2) {
        let heading = heading_between(pair[0], pair[1]);
        if let Some(p) = table.price(grid.index(pair[0]), heading) {
            time_s += p.time_s;
            risk_nats += p.risk_nats;
        }
    }
    Some(GridPath {
        cells,
        time_s,
        risk_nats,
    })
}

/// The heading from `a` to its neighbour `b`.
pub fn heading_between(a: Cell, b: Cell) -> usize {
    let step = (
        b.row as isize - a.row as isize,
        b.col as isize - a.col as isize,
    );
    HEADINGS.iter().position(|h| *h == step).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(rows: usize, cols: usize) -> ElevationGrid {
        ElevationGrid::new(rows, cols, 1.0, vec![0.0; rows * cols]).unwrap()
    }

    #[test]
    fn on_flat_ground_the_fastest_path_is_the_straight_line() {
        let grid = flat(5, 9);
        let table = PriceTable::build(&grid, |e| {
            Some(EdgePrice {
                time_s: e.length_m,
                risk_nats: 0.0,
            })
        });
        let (start, goal) = (Cell { row: 2, col: 0 }, Cell { row: 2, col: 8 });
        let path = cheapest_path(&grid, &table, start, goal, 0.0).unwrap();
        assert_eq!(path.cells.len(), 9);
        assert!(path.cells.iter().all(|c| c.row == 2));
        assert!((path.time_s - 8.0).abs() < 1e-12);
    }

    #[test]
    fn a_risky_band_is_crossed_at_zero_mu_and_avoided_at_a_large_one() {
        // Column 4 is risky except in row 0: the detour costs time.
        let grid = flat(7, 9);
        let table = PriceTable::build(&grid, |e| {
            Some(EdgePrice {
                time_s: e.length_m,
                risk_nats: if e.to.col == 4 && e.to.row > 0 {
                    1.0
                } else {
                    0.0
                },
            })
        });
        let (start, goal) = (Cell { row: 6, col: 0 }, Cell { row: 6, col: 8 });
        let fast = cheapest_path(&grid, &table, start, goal, 0.0).unwrap();
        assert!((fast.time_s - 8.0).abs() < 1e-12);
        assert!((fast.risk_nats - 1.0).abs() < 1e-12);
        assert_eq!(table.passable(), 7 * 9 * 8 - 2 * (7 + 9) * 3 + 4);
        let safe = cheapest_path(&grid, &table, start, goal, 100.0).unwrap();
        assert_eq!(safe.risk_nats, 0.0);
        assert!(safe.cells.contains(&Cell { row: 0, col: 4 }));
        // Up to row 0 at column 4 and back down: twice 4 diagonals and 2
        // straight steps.
        let detour = 2.0 * (4.0 * std::f64::consts::SQRT_2 + 2.0);
        // Times are held as f32.
        assert!((safe.time_s - detour).abs() < 1e-5, "{}", safe.time_s);
    }

    #[test]
    fn no_path_through_a_wall_of_impassable_edges() {
        let grid = flat(3, 5);
        let table = PriceTable::build(&grid, |e| {
            (e.to.col != 2).then_some(EdgePrice {
                time_s: 1.0,
                risk_nats: 0.0,
            })
        });
        let none = cheapest_path(
            &grid,
            &table,
            Cell { row: 1, col: 0 },
            Cell { row: 1, col: 4 },
            0.0,
        );
        assert_eq!(none, None);
    }
}

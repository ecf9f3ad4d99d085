//! A plan within a risk budget (method.md §13.3): paths of the surrogate
//! `time + mu (-ln P(safe))` for a sequence of `mu`, each judged by the
//! route's joint predictive, `mu` raised until the joint P(unsafe) meets
//! the budget and then bisected towards the least cost that meets it.

use super::grid::{Cell, ElevationGrid};
use super::search::{GridPath, PriceTable, cheapest_path};

/// How a path fares by the joint predictive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Judged {
    /// The route's joint P(some climb's slip reaches the threshold).
    pub p_unsafe: f64,
    /// Its Monte Carlo standard error (0 when computed exactly).
    pub standard_error: f64,
    /// The objective (median time or energy of the whole route).
    pub cost: f64,
}

/// Standard errors a judged P(unsafe) is raised by before it is held to
/// the budget: a path whose estimate is under the budget by less is not
/// taken as meeting it, so the answer's own, finer evaluation (and the
/// route's true risk) meets it too, one-sided at about 97.7%.
pub const BUDGET_MARGIN_SE: f64 = 2.0;

impl Judged {
    /// Whether it meets `max_p_unsafe`, by [`BUDGET_MARGIN_SE`] standard
    /// errors (method.md §13.3).
    pub fn meets(&self, max_p_unsafe: f64) -> bool {
        self.p_unsafe + BUDGET_MARGIN_SE * self.standard_error <= max_p_unsafe
    }
}

/// One path the search tried.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// The surrogate's risk weight (s per nat) that gave it.
    pub mu: f64,
    /// The path.
    pub path: GridPath,
    /// Its joint evaluation.
    pub judged: Judged,
}

/// The paths tried, each once, in order of `mu`, and the one chosen: the
/// least cost among those whose joint P(unsafe) meets the budget.
#[derive(Debug, Clone, PartialEq)]
pub struct BudgetPlan {
    /// The cost-risk front.
    pub candidates: Vec<Candidate>,
    /// Index into `candidates`; `None` if no path met the budget.
    pub chosen: Option<usize>,
}

/// Doublings of `mu` tried before the budget is declared out of reach: a
/// factor of about 1.7e7 over the first, by then the surrogate's risk
/// term outweighs any time on the map.
const MAX_DOUBLINGS: usize = 24;
/// Bisection steps between the last `mu` that missed and the first that
/// met the budget.
const BISECTIONS: usize = 10;

/// Plans from `start` to `goal` so that `judge`'s P(unsafe) is at most
/// `max_p_unsafe`; `Ok(None)` if no drivable path joins them. `judge`
/// evaluates a path's joint risk and cost; it is called once per
/// distinct path.
pub fn plan_within_budget<E>(
    grid: &ElevationGrid,
    table: &PriceTable,
    start: Cell,
    goal: Cell,
    max_p_unsafe: f64,
    mut judge: impl FnMut(&GridPath) -> Result<Judged, E>,
) -> Result<Option<BudgetPlan>, E> {
    let mut tried: Vec<Candidate> = Vec::new();
    let mut attempt = |mu: f64, tried: &mut Vec<Candidate>| -> Result<Option<usize>, E> {
        let Some(path) = cheapest_path(grid, table, start, goal, mu) else {
            return Ok(None);
        };
        if let Some(at) = tried.iter().position(|c| c.path.cells == path.cells) {
            return Ok(Some(at));
        }
        let judged = judge(&path)?;
        tried.push(Candidate { mu, path, judged });
        Ok(Some(tried.len() - 1))
    };
    let meets = |c: &Candidate| c.judged.meets(max_p_unsafe);
    let Some(fastest) = attempt(0.0, &mut tried)? else {
        return Ok(None);
    };
    if !meets(&tried[fastest]) {
        // The first weight makes the fastest path's risk term a quarter
        // of its time.
        let first = &tried[fastest].path;
        let mut mu = 0.25 * first.time_s / first.risk_nats.max(1e-9);
        let mut missed = 0.0;
        let mut met = None;
        for _ in 0..MAX_DOUBLINGS {
            let at = attempt(mu, &mut tried)?.unwrap_or(fastest);
            if meets(&tried[at]) {
                met = Some(mu);
                break;
            }
            missed = mu;
            mu *= 2.0;
        }
        if let Some(mut hi) = met {
            let mut lo = missed;
            for _ in 0..BISECTIONS {
                let mid = if lo > 0.0 { (lo * hi).sqrt() } else { 0.5 * hi };
                let at = attempt(mid, &mut tried)?.unwrap_or(fastest);
                if meets(&tried[at]) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
        }
    }
    tried.sort_by(|a, b| a.mu.total_cmp(&b.mu));
    let chosen = tried
        .iter()
        .enumerate()
        .filter(|(_, c)| meets(c))
        .min_by(|(_, a), (_, b)| {
            a.judged
                .cost
                .total_cmp(&b.judged.cost)
                .then(a.judged.p_unsafe.total_cmp(&b.judged.p_unsafe))
        })
        .map(|(i, _)| i);
    Ok(Some(BudgetPlan {
        candidates: tried,
        chosen,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::grid::Edge;
    use crate::planning::search::EdgePrice;

    /// A flat 21 x 21 map with a hill in the middle (a cone 2 m high,
    /// radius 6 cells: its flanks climb at 18 degrees).
    fn hill() -> ElevationGrid {
        let n = 21;
        let z = (0..n * n)
            .map(|i| {
                let (r, c) = ((i / n) as f64 - 10.0, (i % n) as f64 - 10.0);
                (2.0 * (1.0 - r.hypot(c) / 6.0)).max(0.0)
            })
            .collect();
        ElevationGrid::new(n, n, 1.0, z).unwrap()
    }

    /// An edge's P(unsafe) rises with its climb: 0 on the flat, 4% at
    /// 18 degrees.
    fn p_unsafe(e: &Edge) -> f64 {
        if e.pitch_deg <= 0.0 {
            0.0
        } else {
            -(-(e.pitch_deg / 40.0).powi(4)).exp_m1()
        }
    }

    fn table(grid: &ElevationGrid) -> PriceTable {
        PriceTable::build(grid, |e| {
            Some(EdgePrice {
                time_s: e.ground_length_m(),
                risk_nats: -(1.0 - p_unsafe(e)).ln(),
            })
        })
    }

    /// The judge of these tests: edges independent, so the joint P(unsafe)
    /// is one minus the product of P(safe), and the cost is the time.
    fn judge(grid: &ElevationGrid) -> impl FnMut(&GridPath) -> Result<Judged, ()> + '_ {
        |path| {
            let mut safe = 1.0;
            for pair in path.cells.windows(2) {
                let h = crate::planning::search::heading_between(pair[0], pair[1]);
                safe *= 1.0 - p_unsafe(&grid.edge(pair[0], h).unwrap());
            }
            Ok(Judged {
                p_unsafe: 1.0 - safe,
                standard_error: 0.0,
                cost: path.time_s,
            })
        }
    }

    fn crosses_the_hill(path: &GridPath) -> bool {
        path.cells
            .iter()
            .any(|c| (c.row as f64 - 10.0).hypot(c.col as f64 - 10.0) < 3.0)
    }

    #[test]
    fn a_tight_budget_goes_round_the_hill_and_a_loose_one_over_it() {
        let grid = hill();
        let table = table(&grid);
        let (start, goal) = (Cell { row: 10, col: 0 }, Cell { row: 10, col: 20 });
        let loose = plan_within_budget(&grid, &table, start, goal, 0.5, judge(&grid))
            .unwrap()
            .unwrap();
        let over = &loose.candidates[loose.chosen.unwrap()];
        assert_eq!(over.mu, 0.0, "the fastest path meets a loose budget");
        assert!(crosses_the_hill(&over.path));
        assert!(over.judged.p_unsafe > 0.05, "{:?}", over.judged);

        let tight = plan_within_budget(&grid, &table, start, goal, 0.01, judge(&grid))
            .unwrap()
            .unwrap();
        let round = &tight.candidates[tight.chosen.unwrap()];
        assert!(round.judged.p_unsafe <= 0.01, "{:?}", round.judged);
        assert!(!crosses_the_hill(&round.path));
        assert!(round.judged.cost > over.judged.cost);
        // The front: the risk falls as mu rises.
        let risks: Vec<f64> = tight.candidates.iter().map(|c| c.judged.p_unsafe).collect();
        assert!(risks.windows(2).all(|w| w[1] <= w[0] + 1e-12), "{risks:?}");
        // No candidate meeting the budget is cheaper than the chosen one.
        assert!(
            tight
                .candidates
                .iter()
                .filter(|c| c.judged.p_unsafe <= 0.01)
                .all(|c| c.judged.cost >= round.judged.cost)
        );
    }

    #[test]
    fn a_budget_no_path_meets_is_reported_with_the_paths_tried() {
        // A wall of risky climbs across the whole map.
        let grid = ElevationGrid::new(
            5,
            5,
            1.0,
            (0..25)
                .map(|i| if i % 5 >= 2 { 1.0 } else { 0.0 })
                .collect(),
        )
        .unwrap();
        let table = table(&grid);
        let plan = plan_within_budget(
            &grid,
            &table,
            Cell { row: 2, col: 0 },
            Cell { row: 2, col: 4 },
            1e-6,
            judge(&grid),
        )
        .unwrap()
        .unwrap();
        assert_eq!(plan.chosen, None);
        assert!(!plan.candidates.is_empty());
    }
}

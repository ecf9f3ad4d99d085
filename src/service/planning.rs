//! Plans: the least-cost path on a map whose joint risk meets a budget
//! (method.md §13), from the current model versions, never waiting for
//! training.

use crate::domain::plan::{Baseline, Objective, PlanQuery};
use crate::domain::route::{
    MAX_ROUTE_SEGMENTS, MAX_ROUTE_WORK, RouteQuery, RouteSegment, TerrainRef, TerrainShare,
};
use crate::domain::terrain_map::TerrainMap;
use crate::domain::{FieldError, MissionId};
use travd_engine::planning::budget::{Judged, plan_within_budget};
use travd_engine::planning::grid::{Cell, Edge, ElevationGrid};
use travd_engine::planning::search::{EdgePrice, GridPath, PriceTable, heading_between};

use super::Service;
use super::error::ServiceError;
use super::move_outlook::{
    CurveRequest, PITCH_BIN_DEG, TerrainCurves, map_terrains, move_outlook, require_pitch_only,
    share,
};
use super::plan_views::{FrontPoint, PlanAnswer};
use super::route_views::RouteAnswer;

/// Monte Carlo draws of each path the search judges (at most; the query's
/// own when fewer): the budget's comparison to within about 0.008 (two
/// standard errors at p = 0.5) at a fifth of the default cost. The path
/// answered is evaluated again at the query's draws.
const SEARCH_SAMPLES: usize = 4_000;

impl Service {
    /// Plans a route for mission `id` on a stored map (method.md §13).
    #[tracing::instrument(skip_all, fields(mission = id.as_str(), map = q.map.as_str()))]
    pub fn plan(&self, id: &MissionId, q: &PlanQuery) -> Result<PlanAnswer, ServiceError> {
        self.plan_with_route(id, q).map(|(answer, _)| answer)
    }

    /// [`Self::plan`], with the route query of its legs: what an
    /// evaluation judges again by `route` at more draws.
    pub fn plan_with_route(
        &self,
        id: &MissionId,
        q: &PlanQuery,
    ) -> Result<(PlanAnswer, RouteQuery), ServiceError> {
        let mission = self.mission(id)?;
        require_pitch_only(id, &mission.features)?;
        let map = self.map(&q.map)?;
        let cell = |field: &str, p: crate::domain::plan::MapPoint| {
            map.cell_at(p.x, p.y)
                .map(|(row, col)| Cell { row, col })
                .ok_or_else(|| {
                    ServiceError::Field(FieldError::new(
                        field,
                        format!("({}, {}) is not on map {}", p.x, p.y, map.name),
                    ))
                })
        };
        let (start, goal) = (cell("start", q.start)?, cell("goal", q.goal)?);
        let grid = ElevationGrid::new(map.rows, map.cols, map.cell_m, map.elevation_m.clone())?;
        let terrains = map_terrains(&map, id);
        let curves = self.terrain_curves(
            &mission.features,
            &terrains,
            &grid,
            CurveRequest {
                y_threshold: q.settings.y_threshold,
                noise: q.settings.noise,
                cvar_alpha: (q.baseline == Some(Baseline::Endo2023))
                    .then_some(q.settings.cvar_alpha),
                power: false,
            },
        )?;
        let table = price_table(&grid, &map, &curves, q);
        let mut search = q.clone();
        search.settings.samples = q.settings.samples.min(SEARCH_SAMPLES);
        let with_power = q.objective == Objective::Energy;
        // A baseline's path is its own search's at mu = 0 (its prices hold
        // no risk term): one candidate, judged as travd's are.
        let budget = if q.baseline.is_some() {
            1.0
        } else {
            q.max_p_unsafe
        };
        let planned = plan_within_budget(&grid, &table, start, goal, budget, |path| {
            let route = route_of(&grid, &map, &terrains, path, &search)?;
            let answer = self.evaluate_route_of(id, &route, with_power)?;
            Ok::<_, ServiceError>(Judged {
                p_unsafe: answer.p_risk,
                standard_error: answer.p_safe.standard_error,
                cost: objective_cost(&answer, q.objective)?,
            })
        })?
        .ok_or_else(|| {
            ServiceError::Invalid(format!(
                "no drivable path joins start and goal on map {}: every way is too steep or certain to get stuck",
                map.name
            ))
        })?;
        let front: Vec<FrontPoint> = planned
            .candidates
            .iter()
            .map(|c| FrontPoint::of(c, q.max_p_unsafe))
            .collect();
        // Unmet, the safest path tried is answered, marked as such.
        let shown = planned.chosen.unwrap_or_else(|| {
            planned
                .candidates
                .iter()
                .enumerate()
                .min_by(|a, b| a.1.judged.p_unsafe.total_cmp(&b.1.judged.p_unsafe))
                .map_or(0, |(i, _)| i)
        });
        let candidate = &planned.candidates[shown];
        let route = route_of(&grid, &map, &terrains, &candidate.path, q)?;
        let evaluation = self.evaluate_route(id, &route)?;
        // Judged again at the query's draws, which decide.
        let within_budget = planned.chosen.is_some() && evaluation.p_risk <= q.max_p_unsafe;
        let answer = PlanAnswer::of(
            &map,
            q,
            within_budget,
            candidate,
            route.segments.clone(),
            evaluation,
            front,
        );
        Ok((answer, route))
    }
}

/// The surrogate's price of every edge (method.md §13.2): its time at
/// the commanded speed and its risk in nats, -ln P(safe), from its
/// outlook; a move that cannot be driven (stuck, or certain to slip past
/// the threshold) has none.
fn price_table(
    grid: &ElevationGrid,
    map: &TerrainMap,
    curves: &[TerrainCurves],
    q: &PlanQuery,
) -> PriceTable {
    // Endo et al. price a move by its CVaR slip and no risk term.
    let endo = q.baseline == Some(Baseline::Endo2023);
    PriceTable::build(grid, |e: &Edge| {
        let m = move_outlook(map, curves, e, grid.index(e.to), q.settings.speed_m_s, endo);
        let p_unsafe = if endo { 0.0 } else { m.p_unsafe };
        (m.seconds_per_m.is_finite() && p_unsafe < 1.0).then(|| EdgePrice {
            time_s: m.seconds_per_m * e.ground_length_m(),
            risk_nats: -(1.0 - p_unsafe).ln(),
        })
    })
}

/// A path as the route the evaluator takes: runs of moves at one pitch
/// (within a tolerance) over cells of one terrain mix merged into a
/// segment.
fn route_of(
    grid: &ElevationGrid,
    map: &TerrainMap,
    terrains: &[TerrainRef],
    path: &GridPath,
    q: &PlanQuery,
) -> Result<RouteQuery, ServiceError> {
    let same_terrain =
        |a: usize, b: usize| (0..terrains.len()).all(|k| share(map, k, a) == share(map, k, b));
    let moves: Vec<Leg> = path
        .cells
        .windows(2)
        .filter_map(|pair| grid.edge(pair[0], heading_between(pair[0], pair[1])))
        .map(|e| Leg {
            run_m: e.length_m,
            rise_m: grid.elevation(e.to) - grid.elevation(e.from),
            cell: grid.index(e.to),
        })
        .collect();
    // Moves within half a pitch bin of their leg's pitch, on one terrain
    // mix, make one leg; a path of more legs than a route takes is merged
    // again at twice the tolerance until it fits (method.md §13.3).
    let mut tolerance = 0.5 * PITCH_BIN_DEG;
    let runs = loop {
        let runs = merge_legs(&moves, tolerance, &same_terrain);
        if runs.len() <= MAX_ROUTE_SEGMENTS || tolerance > 90.0 {
            break runs;
        }
        tolerance *= 2.0;
    };
    if runs.len() > MAX_ROUTE_SEGMENTS {
        return Err(ServiceError::Invalid(format!(
            "the path crosses {} terrain changes, more than a route evaluates ({MAX_ROUTE_SEGMENTS}): plan on a coarser map",
            runs.len()
        )));
    }
    if (q.settings.samples as u64).saturating_mul(runs.len() as u64) > MAX_ROUTE_WORK {
        return Err(ServiceError::Field(FieldError::new(
            "samples",
            format!(
                "{} draws of the path's {} legs is over {MAX_ROUTE_WORK} segment draws: ask for fewer",
                q.settings.samples,
                runs.len()
            ),
        )));
    }
    let segments = runs
        .iter()
        .map(|r| RouteSegment {
            length_m: r.run_m.hypot(r.rise_m),
            pitch_deg: r.rise_m.atan2(r.run_m).to_degrees(),
            roll_deg: None,
            roughness_m: None,
            terrain: if map.terrain.is_empty() {
                Vec::new()
            } else {
                // Renormalised: a map's cells sum to 1 within its
                // tolerance, a route's more tightly.
                let total: f64 = (0..terrains.len()).map(|k| share(map, k, r.cell)).sum();
                terrains
                    .iter()
                    .enumerate()
                    .map(|(k, t)| TerrainShare {
                        terrain: t.clone(),
                        probability: share(map, k, r.cell) / total,
                    })
                    .filter(|s| s.probability > 0.0)
                    .collect()
            },
        })
        .collect();
    Ok(RouteQuery {
        segments,
        settings: q.settings,
        on_extrapolation: q.on_extrapolation,
    })
}

/// A stretch of a path: its horizontal run, its rise and the cell whose
/// terrain it is on.
#[derive(Debug, Clone, Copy)]
struct Leg {
    run_m: f64,
    rise_m: f64,
    cell: usize,
}

impl Leg {
    fn pitch_deg(&self) -> f64 {
        self.rise_m.atan2(self.run_m).to_degrees()
    }
}

/// Consecutive moves merged into legs: a move joins the leg before it
/// when their terrain mixes are the same and its pitch is within
/// `tolerance` degrees of the leg's.
fn merge_legs(
    moves: &[Leg],
    tolerance: f64,
    same_terrain: &impl Fn(usize, usize) -> bool,
) -> Vec<Leg> {
    let mut legs: Vec<Leg> = Vec::new();
    for m in moves {
        match legs.last_mut() {
            Some(leg)
                if same_terrain(leg.cell, m.cell)
                    && (leg.pitch_deg() - m.pitch_deg()).abs() <= tolerance =>
            {
                leg.run_m += m.run_m;
                leg.rise_m += m.rise_m;
            }
            _ => legs.push(*m),
        }
    }
    legs
}

fn objective_cost(answer: &RouteAnswer, objective: Objective) -> Result<f64, ServiceError> {
    let median = match objective {
        Objective::Time => answer.time_s.median,
        Objective::Energy => {
            answer
                .energy_j
                .as_ref()
                .ok_or_else(|| {
                    ServiceError::Invalid(
                        "an energy objective needs a power model on every terrain of the map"
                            .into(),
                    )
                })?
                .median
        }
    };
    Ok(median.unwrap_or(f64::INFINITY))
}

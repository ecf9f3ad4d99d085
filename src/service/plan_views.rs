//! What a plan answers (method.md §13): the path on the map, the route it
//! makes with that route's whole evaluation, and the cost-risk front of
//! the paths tried.

use serde::Serialize;

use crate::domain::MapName;
use crate::domain::plan::PlanQuery;
use crate::domain::route::RouteSegment;
use crate::domain::terrain_map::TerrainMap;
use travd_engine::planning::budget::Candidate;

use super::route_views::{RouteAnswer, TerrainShareView};

/// A GeoJSON LineString in the map's coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct LineString {
    /// Always `LineString`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// The cell centres passed, (x, y) each, start to goal.
    pub coordinates: Vec<[f64; 2]>,
}

/// One leg of the planned route, as a route query takes it.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct PlannedSegment {
    /// Length driven (m).
    pub length_m: f64,
    /// Pitch (degrees): negative is a descent.
    pub pitch_deg: f64,
    /// The terrains it may be on; empty: the mission's own surface.
    pub terrain: Vec<TerrainShareView>,
}

impl PlannedSegment {
    fn of(s: &RouteSegment) -> Self {
        Self {
            length_m: s.length_m,
            pitch_deg: s.pitch_deg,
            terrain: s
                .terrain
                .iter()
                .map(|t| TerrainShareView::of(&t.terrain, t.probability))
                .collect(),
        }
    }
}

/// One path the planner tried.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct FrontPoint {
    /// The surrogate's risk weight (s per nat) that found it.
    pub mu: f64,
    /// The route's joint P(unsafe), from its evaluation.
    pub p_unsafe: f64,
    /// The objective's median (s or J); `null`: infinite.
    pub cost: Option<f64>,
    /// Whether it meets the budget: its P(unsafe) two standard errors up
    /// is at most the budget.
    pub within_budget: bool,
    /// Cells passed.
    pub cells: usize,
    /// The surrogate's sum of median times (s).
    pub surrogate_time_s: f64,
    /// One minus the product of its moves' P(safe): what the risk would
    /// be were the moves independent.
    pub independent_p_unsafe: f64,
}

impl FrontPoint {
    /// The point of `c` under `budget`.
    pub fn of(c: &Candidate, budget: f64) -> Self {
        Self {
            mu: c.mu,
            p_unsafe: c.judged.p_unsafe,
            cost: c.judged.cost.is_finite().then_some(c.judged.cost),
            within_budget: c.judged.meets(budget),
            cells: c.path.cells.len(),
            surrogate_time_s: c.path.time_s,
            independent_p_unsafe: -(-c.path.risk_nats).exp_m1(),
        }
    }
}

/// A plan.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct PlanAnswer {
    /// The map planned on.
    pub map: MapName,
    /// The budget: the most the route's joint P(unsafe) may be.
    pub max_p_unsafe: f64,
    /// `time` or `energy`.
    pub objective: &'static str,
    /// The baseline that planned instead of travd (`endo2023`), if any.
    pub baseline: Option<&'static str>,
    /// Whether the route meets the budget; if no path tried did, the
    /// route is the safest one tried.
    pub within_budget: bool,
    /// The risk weight that found the route.
    pub mu: f64,
    /// The route on the map.
    pub path: LineString,
    /// Its legs, as `route` takes them.
    pub segments: Vec<PlannedSegment>,
    /// Its evaluation by the joint predictive, as `route` answers it.
    pub evaluation: RouteAnswer,
    /// Every path tried, by risk weight.
    pub front: Vec<FrontPoint>,
}

impl PlanAnswer {
    /// The answer for `chosen` on `map`.
    pub fn of(
        map: &TerrainMap,
        q: &PlanQuery,
        within_budget: bool,
        chosen: &Candidate,
        segments: Vec<RouteSegment>,
        evaluation: RouteAnswer,
        front: Vec<FrontPoint>,
    ) -> Self {
        Self {
            map: map.name.clone(),
            max_p_unsafe: q.max_p_unsafe,
            objective: q.objective.name(),
            baseline: q.baseline.map(|b| b.name()),
            within_budget,
            mu: chosen.mu,
            path: LineString {
                kind: "LineString",
                coordinates: chosen
                    .path
                    .cells
                    .iter()
                    .map(|c| {
                        let (x, y) = map.centre(c.row, c.col);
                        [x, y]
                    })
                    .collect(),
            },
            segments: segments.iter().map(PlannedSegment::of).collect(),
            evaluation,
            front,
        }
    }
}

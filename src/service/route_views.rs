//! What a route query gives (method.md §11), as plain data the transports
//! translate. An infinite time or energy (the rover stuck) is `None`.

use serde::Serialize;

use super::prediction_views::PointSupport;
use crate::domain::route::{RouteQuery, RouteSegment, TerrainRef};
use crate::domain::{DomainName, MissionId};
use travd_engine::base::support::{PointSupport as EngineSupport, extrapolated_positions};
use travd_engine::route::{
    Estimate, IndexSpread, Noise, RouteEvaluation, SegmentEvaluation, Spread,
};

/// A value, or `None` when it is infinite.
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// A quantity's median and central 95% interval; `null` is infinite (the
/// rover stuck).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SpreadView {
    /// Median.
    pub median: Option<f64>,
    /// 2.5% quantile.
    pub lower: Option<f64>,
    /// 97.5% quantile.
    pub upper: Option<f64>,
}

impl From<Spread> for SpreadView {
    fn from(s: Spread) -> Self {
        Self {
            median: finite(s.median),
            lower: finite(s.lower),
            upper: finite(s.upper),
        }
    }
}

/// An index's predictive mean and central 95% interval at a segment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct IndexSpreadView {
    /// Mean.
    pub mean: f64,
    /// 2.5% quantile.
    pub lower: f64,
    /// 97.5% quantile.
    pub upper: f64,
}

impl From<IndexSpread> for IndexSpreadView {
    fn from(s: IndexSpread) -> Self {
        Self {
            mean: s.mean,
            lower: s.lower,
            upper: s.upper,
        }
    }
}

/// A terrain a segment may be on.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct TerrainShareView {
    /// The mission whose model predicts it, or
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mission: Option<MissionId>,
    /// the library domain whose reference GPR does.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub domain: Option<DomainName>,
    /// Its probability.
    pub probability: f64,
}

impl TerrainShareView {
    /// The view of `terrain` at `probability`.
    pub fn of(terrain: &TerrainRef, probability: f64) -> Self {
        let (mission, domain) = match terrain {
            TerrainRef::Mission(m) => (Some(m.clone()), None),
            TerrainRef::Domain(d) => (None, Some(d.clone())),
        };
        Self {
            mission,
            domain,
            probability,
        }
    }
}

/// Which model versions answered for one terrain.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct TerrainModels {
    /// The terrain (probability 1 here).
    #[serde(flatten)]
    pub terrain: TerrainShareView,
    /// Slip model version (a mission's) or data version (a domain's).
    pub slip_version: u64,
    /// The same for power; `null`: no power model, so no energy.
    pub power_version: Option<u64>,
}

/// One segment's answer.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SegmentAnswer {
    /// Length (m).
    pub length_m: f64,
    /// Pitch (degrees).
    pub pitch_deg: f64,
    /// Negative pitch: braked at the commanded speed, slip not predicted.
    pub descent: bool,
    /// The terrains it may be on (empty: the mission's surface).
    pub terrain: Vec<TerrainShareView>,
    /// Slip (`null` on a descent).
    pub slip: Option<IndexSpreadView>,
    /// P(slip >= y_threshold).
    pub p_risk: f64,
    /// P(slip >= 1): stuck.
    pub p_stuck: f64,
    /// Power (W), when every terrain has a power model.
    pub power: Option<IndexSpreadView>,
    /// Time (s): length / (speed (1 - slip)).
    pub time_s: SpreadView,
    /// Time at the mean slip (s), length / (speed (1 - mean)); `null`:
    /// the mean slip is 1 or more.
    pub time_at_mean_slip_s: Option<f64>,
    /// Energy (J): power x time.
    pub energy_j: Option<SpreadView>,
    /// Where the segment stands on its terrains' data (a climb's slip
    /// models, a descent's power models); `null` on a descent no power
    /// model answers.
    pub support: Option<PointSupport>,
}

impl SegmentAnswer {
    fn of(s: &RouteSegment, e: &SegmentEvaluation, support: Option<EngineSupport>) -> Self {
        Self {
            length_m: s.length_m,
            pitch_deg: s.pitch_deg,
            descent: s.descent(),
            terrain: s
                .terrain
                .iter()
                .map(|t| TerrainShareView::of(&t.terrain, t.probability))
                .collect(),
            slip: e.slip.map(Into::into),
            p_risk: e.p_risk,
            p_stuck: e.p_stuck,
            power: e.power.map(Into::into),
            time_s: e.time_s.into(),
            time_at_mean_slip_s: finite(e.time_at_mean_slip_s),
            energy_j: e.energy_j.map(Into::into),
            support: support.map(Into::into),
        }
    }
}

/// A Monte Carlo probability with its standard error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct EstimateView {
    /// The probability.
    pub p: f64,
    /// Its standard error, sqrt(p (1 - p) / samples).
    pub standard_error: f64,
}

impl From<Estimate> for EstimateView {
    fn from(e: Estimate) -> Self {
        Self {
            p: e.p,
            standard_error: e.standard_error,
        }
    }
}

/// A route's answer.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct RouteAnswer {
    /// The asking mission.
    pub mission: MissionId,
    /// The models that answered, one per terrain the route touches.
    pub terrains: Vec<TerrainModels>,
    /// Slip no climb may reach.
    pub y_threshold: f64,
    /// Commanded speed (m/s).
    pub speed_m_s: f64,
    /// `observed` (each segment's slip and power an observation, noise
    /// included, as the point risk) or `latent`.
    pub noise: &'static str,
    /// Monte Carlo draws of the whole route.
    pub samples: usize,
    /// Their seed.
    pub seed: u64,
    /// P(no climb's slip reaches y_threshold), from the joint predictive.
    pub p_safe: EstimateView,
    /// 1 - p_safe.
    pub p_risk: f64,
    /// P(some climb's slip reaches 1).
    pub p_stuck: EstimateView,
    /// Total time (s).
    pub time_s: SpreadView,
    /// CVaR level of the time.
    pub cvar_alpha: f64,
    /// Mean of the worst (1 - cvar_alpha) share of total times (s);
    /// `null`: infinite (stuck draws in that share).
    pub time_cvar_s: Option<f64>,
    /// Total energy (J), when every terrain has a power model.
    pub energy_j: Option<SpreadView>,
    /// The budget asked about (J).
    pub energy_budget_j: Option<f64>,
    /// P(total energy > budget).
    pub p_over_budget: Option<EstimateView>,
    /// The climb with the highest p_risk.
    pub riskiest_segment: Option<usize>,
    /// Per segment, in driving order.
    pub segments: Vec<SegmentAnswer>,
    /// The segments whose answer is an extrapolation (their `support`
    /// says so).
    pub extrapolated_segments: Vec<usize>,
}

impl RouteAnswer {
    /// The answer to `q` from its evaluation.
    pub fn of(
        mission: MissionId,
        terrains: Vec<TerrainModels>,
        q: &RouteQuery,
        e: RouteEvaluation,
        support: Vec<Option<EngineSupport>>,
    ) -> Self {
        let extrapolated_segments =
            extrapolated_positions(support.iter().map(|s| s.is_some_and(|s| s.extrapolated)));
        Self {
            mission,
            terrains,
            y_threshold: q.settings.y_threshold,
            speed_m_s: q.settings.speed_m_s,
            noise: match q.settings.noise {
                Noise::Observed => "observed",
                Noise::Latent => "latent",
            },
            samples: q.settings.samples,
            seed: q.settings.seed,
            p_safe: e.p_safe.into(),
            p_risk: 1.0 - e.p_safe.p,
            p_stuck: e.p_stuck.into(),
            time_s: e.time_s.into(),
            cvar_alpha: q.settings.cvar_alpha,
            time_cvar_s: finite(e.time_cvar_s),
            energy_j: e.energy_j.map(Into::into),
            energy_budget_j: q.settings.energy_budget_j,
            p_over_budget: e.p_over_budget.map(Into::into),
            riskiest_segment: e.riskiest_segment,
            segments: q
                .segments
                .iter()
                .zip(&e.segments)
                .zip(support)
                .map(|((s, e), support)| SegmentAnswer::of(s, e, support))
                .collect(),
            extrapolated_segments,
        }
    }
}

/// One route's place in a comparison.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct RankedRoute {
    /// Its name.
    pub name: String,
    /// Its position in the request.
    pub route: usize,
    /// P(some climb reaches y_threshold).
    pub p_risk: f64,
    /// Median total energy (J); `null`: no power model, or infinite.
    pub energy_median_j: Option<f64>,
    /// Median total time (s); `null`: infinite.
    pub time_median_s: Option<f64>,
}

/// Routes ranked by risk, then energy, then time.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct RouteComparison {
    /// Safest first.
    pub ranking: Vec<RankedRoute>,
    /// Every route's answer, in request order.
    pub routes: Vec<RouteAnswer>,
}

impl RouteComparison {
    /// Ranks `routes` (named, in request order). Each route's draws have
    /// their own seed (the same by default, so the routes share random
    /// numbers and their differences are less noisy than their risks).
    pub fn of(routes: Vec<(String, RouteAnswer)>) -> Self {
        let key = |v: Option<f64>| v.unwrap_or(f64::INFINITY);
        let mut ranking: Vec<RankedRoute> = routes
            .iter()
            .enumerate()
            .map(|(i, (name, a))| RankedRoute {
                name: name.clone(),
                route: i,
                p_risk: a.p_risk,
                energy_median_j: a.energy_j.and_then(|e| e.median),
                time_median_s: a.time_s.median,
            })
            .collect();
        ranking.sort_by(|a, b| {
            a.p_risk
                .total_cmp(&b.p_risk)
                .then(key(a.energy_median_j).total_cmp(&key(b.energy_median_j)))
                .then(key(a.time_median_s).total_cmp(&key(b.time_median_s)))
                .then(a.route.cmp(&b.route))
        });
        Self {
            ranking,
            routes: routes.into_iter().map(|(_, a)| a).collect(),
        }
    }
}

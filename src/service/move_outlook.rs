//! What a move between neighbouring cells of a map is expected to cost
//! under a mission's models (method.md §13.2, §13.5): each terrain's
//! predictive once per pitch bin, then every move by interpolation, so a
//! plan's prices and a map's layers are the same numbers.

use faer::Mat;

use crate::domain::MissionId;
use crate::domain::route::TerrainRef;
use crate::domain::terrain_map::{MapTerrain, TerrainMap};
use crate::samples::{Feature, Index};
use travd_engine::planning::grid::{Cell, Edge, ElevationGrid};
use travd_engine::route::{Noise, STUCK_SLIP};

use super::Service;
use super::error::ServiceError;

/// Width of the pitch bins a move's outlook is interpolated from
/// (degrees): the models are queried once per bin and terrain, not once
/// per move.
pub(super) const PITCH_BIN_DEG: f64 = 0.05;

/// What each terrain's models say at each pitch bin from 0 up.
pub(super) struct TerrainCurves {
    /// P(slip >= threshold).
    p_unsafe: Vec<f64>,
    /// The median slip.
    median: Vec<f64>,
    /// The slip's upper CVaR (Endo et al.'s cost); empty unless asked.
    cvar: Vec<f64>,
    /// The median power (W); empty unless asked or without a power model.
    power: Vec<f64>,
}

/// Which statistics of each terrain the curves hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct CurveRequest {
    /// The slip a climb must not reach.
    pub y_threshold: f64,
    /// An observation's predictive or the latent function's.
    pub noise: Noise,
    /// The CVaR level, when a move is priced by its slip's CVaR.
    pub cvar_alpha: Option<f64>,
    /// Whether the median power is wanted.
    pub power: bool,
}

/// One move's expected cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct MoveOutlook {
    /// P(slip >= threshold), the cell's terrains weighted by their
    /// probabilities; 0 on a descent.
    pub p_unsafe: f64,
    /// The terrains' median (or CVaR) slip, weighted; NaN on a descent,
    /// which is braked and not modelled by slip.
    pub slip: f64,
    /// Seconds per metre of ground: the terrains' times weighted;
    /// infinite when one of them is stuck (its slip reaches 1).
    pub seconds_per_m: f64,
    /// The terrains' median power, weighted (W); NaN without power models.
    pub power_w: f64,
}

impl TerrainCurves {
    /// Linear interpolation of `v` between the bins around `pitch`.
    fn at(v: &[f64], pitch: f64) -> f64 {
        if v.is_empty() {
            return f64::NAN;
        }
        let t = (pitch / PITCH_BIN_DEG).max(0.0);
        let i = (t.floor() as usize).min(v.len() - 1);
        let j = (i + 1).min(v.len() - 1);
        let f = (t - i as f64).clamp(0.0, 1.0);
        v[i] + f * (v[j] - v[i])
    }
}

/// Refuses a mission that models more than pitch: a map gives each move
/// its pitch alone (method.md §13.1).
pub(super) fn require_pitch_only(id: &MissionId, features: &[Feature]) -> Result<(), ServiceError> {
    if features == [Feature::PitchDeg] {
        return Ok(());
    }
    Err(ServiceError::Invalid(format!(
        "a map gives each move its pitch alone; mission {id} models {}",
        features
            .iter()
            .map(|f| f.name())
            .collect::<Vec<_>>()
            .join(", ")
    )))
}

/// The map's terrains as route terrains: the mission's own surface for a
/// map without layers.
pub(super) fn map_terrains(map: &TerrainMap, id: &MissionId) -> Vec<TerrainRef> {
    if map.terrain.is_empty() {
        return vec![TerrainRef::Mission(id.clone())];
    }
    map.terrain
        .iter()
        .map(|l| match &l.terrain {
            MapTerrain::Mission => TerrainRef::Mission(id.clone()),
            MapTerrain::Domain(d) => TerrainRef::Domain(d.clone()),
        })
        .collect()
}

/// The probability of terrain `k` in the cell at row-major `index`.
pub(super) fn share(map: &TerrainMap, k: usize, index: usize) -> f64 {
    map.terrain.get(k).map_or(1.0, |l| l.probability[index])
}

/// The steepest climb of any move on the grid (degrees).
pub(super) fn steepest_climb(grid: &ElevationGrid) -> f64 {
    let mut steepest: f64 = 0.0;
    for row in 0..grid.rows() {
        for col in 0..grid.cols() {
            for h in 0..8 {
                if let Some(e) = grid.edge(Cell { row, col }, h) {
                    steepest = steepest.max(e.pitch_deg);
                }
            }
        }
    }
    steepest
}

/// A move's outlook (method.md §13.2): a descent is braked at the
/// commanded speed and safe, its power taken at level ground (§11.2); a
/// climb's P(unsafe), slip and power are its destination cell's
/// terrains' at its pitch, weighted by their probabilities, and its time
/// per metre the weighted times, infinite when one of its terrains is
/// stuck (its slip, median or CVaR as asked, reaches 1).
pub(super) fn move_outlook(
    map: &TerrainMap,
    curves: &[TerrainCurves],
    edge: &Edge,
    at: usize,
    speed_m_s: f64,
    by_cvar: bool,
) -> MoveOutlook {
    let descent = edge.pitch_deg < 0.0;
    let (mut p_unsafe, mut slip, mut seconds_per_m, mut power_w) = (0.0, 0.0, 0.0, 0.0);
    for (k, c) in curves.iter().enumerate() {
        let w = share(map, k, at);
        if w <= 0.0 {
            continue;
        }
        power_w += w * TerrainCurves::at(&c.power, edge.pitch_deg);
        if descent {
            continue;
        }
        let s = TerrainCurves::at(if by_cvar { &c.cvar } else { &c.median }, edge.pitch_deg);
        if s >= STUCK_SLIP {
            seconds_per_m = f64::INFINITY;
        }
        p_unsafe += w * TerrainCurves::at(&c.p_unsafe, edge.pitch_deg);
        slip += w * s;
        seconds_per_m += w / (speed_m_s * (1.0 - s).max(0.0));
    }
    if descent {
        return MoveOutlook {
            p_unsafe: 0.0,
            slip: f64::NAN,
            seconds_per_m: 1.0 / speed_m_s,
            power_w,
        };
    }
    MoveOutlook {
        p_unsafe,
        slip,
        seconds_per_m,
        power_w,
    }
}

impl Service {
    /// Each terrain's curves over the pitch bins the grid's climbs need.
    pub(super) fn terrain_curves(
        &self,
        features: &[Feature],
        terrains: &[TerrainRef],
        grid: &ElevationGrid,
        asked: CurveRequest,
    ) -> Result<Vec<TerrainCurves>, ServiceError> {
        let bins = (steepest_climb(grid) / PITCH_BIN_DEG).ceil() as usize + 2;
        let x = Mat::from_fn(bins, 1, |i, _| i as f64 * PITCH_BIN_DEG);
        let observed = asked.noise == Noise::Observed;
        terrains
            .iter()
            .map(|t| {
                let model = self
                    .terrain_model(t, features, Index::Slip)?
                    .ok_or_else(|| ServiceError::NotReady(format!("{t:?} has no slip model")))?;
                let mixtures = model.marginals(&x, observed)?;
                let power = if asked.power {
                    match self.terrain_model(t, features, Index::Power)? {
                        Some(m) => m
                            .marginals(&x, observed)?
                            .iter()
                            .map(|m| m.quantile(0.5))
                            .collect(),
                        None => Vec::new(),
                    }
                } else {
                    Vec::new()
                };
                Ok(TerrainCurves {
                    p_unsafe: mixtures.iter().map(|m| m.sf(asked.y_threshold)).collect(),
                    median: mixtures.iter().map(|m| m.quantile(0.5)).collect(),
                    cvar: match asked.cvar_alpha {
                        Some(alpha) => mixtures.iter().map(|m| m.cvar_upper(alpha)).collect(),
                        None => Vec::new(),
                    },
                    power,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curves(p: f64, slip: f64, power: f64) -> TerrainCurves {
        TerrainCurves {
            p_unsafe: vec![p; 4],
            median: vec![slip; 4],
            cvar: vec![],
            power: vec![power; 4],
        }
    }

    fn grid_and_map(terrain: Vec<crate::domain::terrain_map::TerrainLayer>) -> TerrainMap {
        TerrainMap {
            name: crate::domain::MapName::parse("m", "m").unwrap(),
            description: String::new(),
            origin_x: 0.0,
            origin_y: 2.0,
            cell_m: 1.0,
            rows: 1,
            cols: 2,
            elevation_m: vec![0.0, 0.001],
            terrain,
        }
    }

    #[test]
    fn a_climb_weights_its_terrains_and_a_descent_is_safe_at_the_commanded_speed() {
        use crate::domain::terrain_map::TerrainLayer;
        let layer = |p: [f64; 2]| TerrainLayer {
            terrain: MapTerrain::Mission,
            probability: p.to_vec(),
        };
        let map = grid_and_map(vec![layer([0.5, 0.25]), layer([0.5, 0.75])]);
        let grid = ElevationGrid::new(1, 2, 1.0, map.elevation_m.clone()).unwrap();
        let c = [curves(0.1, 0.2, 100.0), curves(0.3, 0.5, 300.0)];
        let east = grid.edge(Cell { row: 0, col: 0 }, 2).unwrap();
        let m = move_outlook(&map, &c, &east, 1, 0.1, false);
        assert!((m.p_unsafe - (0.25 * 0.1 + 0.75 * 0.3)).abs() < 1e-12);
        assert!((m.slip - (0.25 * 0.2 + 0.75 * 0.5)).abs() < 1e-12);
        let time = 0.25 / (0.1 * 0.8) + 0.75 / (0.1 * 0.5);
        assert!((m.seconds_per_m - time).abs() < 1e-12);
        assert!((m.power_w - 250.0).abs() < 1e-12);
        let west = grid.edge(Cell { row: 0, col: 1 }, 6).unwrap();
        let d = move_outlook(&map, &c, &west, 0, 0.1, false);
        assert_eq!((d.p_unsafe, d.seconds_per_m), (0.0, 10.0));
        assert!(d.slip.is_nan());
        assert!((d.power_w - 200.0).abs() < 1e-12);
        // A terrain stuck at the median makes the climb undrivable.
        let stuck = [curves(0.1, 0.2, 100.0), curves(0.9, 1.0, 300.0)];
        let s = move_outlook(&map, &stuck, &east, 1, 0.1, false);
        assert_eq!(s.seconds_per_m, f64::INFINITY);
        assert!((s.slip - (0.25 * 0.2 + 0.75)).abs() < 1e-12);
    }

    #[test]
    fn a_pitch_between_bins_is_interpolated() {
        let v = [0.0, 1.0, 3.0];
        assert!((TerrainCurves::at(&v, 0.5 * PITCH_BIN_DEG) - 0.5).abs() < 1e-12);
        assert!((TerrainCurves::at(&v, 1.5 * PITCH_BIN_DEG) - 2.0).abs() < 1e-12);
        assert_eq!(TerrainCurves::at(&v, 10.0), 3.0, "held past the last bin");
        assert!(TerrainCurves::at(&[], 1.0).is_nan());
    }
}

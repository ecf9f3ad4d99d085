//! A map's layers under a mission's current models (method.md §13.5):
//! each cell's move along each heading priced as the planner prices it,
//! kept per map, model versions and settings so a dashboard panning over
//! a map, and a plan after it, do not compute a layer twice.

use std::sync::{Arc, Mutex};

use crate::domain::map_layer::{HeadingChoice, LayerKind, LayerQuery, place_window};
use crate::domain::route::TerrainRef;
use crate::domain::terrain_map::TerrainMap;
use crate::domain::{MapName, MissionId};
use crate::samples::{Feature, Index};
use travd_engine::planning::grid::{Cell, ElevationGrid, HEADINGS};
use travd_engine::route::Noise;

use super::Service;
use super::error::ServiceError;
use super::move_outlook::{
    CurveRequest, TerrainCurves, map_terrains, move_outlook, require_pitch_only,
};
use super::route_views::{TerrainModels, TerrainShareView};
use super::routes::TerrainModel;

/// The most cells (one value per cell and heading) the layer cache
/// holds: 128 MiB of f32, four full layers of the largest map.
const CACHED_LAYER_VALUES: usize = 32 << 20;

/// One window of a layer, as every format answers it.
#[derive(Debug, Clone, PartialEq)]
pub struct MapLayer {
    /// The map.
    pub map: MapName,
    /// What each cell shows.
    pub layer: LayerKind,
    /// Which of its moves.
    pub heading: HeadingChoice,
    /// The window's top row and left column on the map.
    pub row: usize,
    /// Left column.
    pub col: usize,
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Map x of the window's left edge (m).
    pub origin_x: f64,
    /// Map y of the window's top edge (m).
    pub origin_y: f64,
    /// Cell side (m).
    pub cell_size_m: f64,
    /// Values row by row from the top: NaN where the cell has no such
    /// move (off the map), infinite where it cannot be driven.
    pub values: Vec<f32>,
    /// The model versions that answered, one per terrain of the map (none
    /// for pitch and roll).
    pub models: Vec<TerrainModels>,
}

impl MapLayer {
    /// The smallest and largest finite value, if any.
    pub fn range(&self) -> Option<(f32, f32)> {
        self.values
            .iter()
            .filter(|v| v.is_finite())
            .fold(None, |r, &v| match r {
                None => Some((v, v)),
                Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
            })
    }
}

/// What a cached layer was computed from.
#[derive(Debug, Clone, PartialEq)]
struct LayerKey {
    mission: String,
    map: String,
    map_fingerprint: u64,
    layer: LayerKind,
    /// Each terrain's slip and power model versions.
    versions: Vec<(u64, Option<u64>)>,
    y_threshold: u64,
    speed_m_s: u64,
    latent: bool,
}

struct CachedLayer {
    key: LayerKey,
    /// Heading-major: every cell's value along heading 0, then 1, ...
    values: Arc<Vec<f32>>,
    last_used: u64,
}

/// Recently computed layers, the least recently used dropped first.
#[derive(Default)]
pub(super) struct LayerCache {
    entries: Mutex<(u64, Vec<CachedLayer>)>,
}

impl LayerCache {
    fn get(&self, key: &LayerKey) -> Option<Arc<Vec<f32>>> {
        let mut guard = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        let (tick, entries) = &mut *guard;
        *tick += 1;
        let found = entries.iter_mut().find(|e| &e.key == key)?;
        found.last_used = *tick;
        Some(found.values.clone())
    }

    fn put(&self, key: LayerKey, values: Arc<Vec<f32>>) {
        let mut guard = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        let (tick, entries) = &mut *guard;
        *tick += 1;
        entries.retain(|e| e.key != key);
        entries.push(CachedLayer {
            key,
            values,
            last_used: *tick,
        });
        while entries.iter().map(|e| e.values.len()).sum::<usize>() > CACHED_LAYER_VALUES
            && entries.len() > 1
        {
            if let Some(oldest) = (0..entries.len()).min_by_key(|&i| entries[i].last_used) {
                entries.swap_remove(oldest);
            }
        }
    }
}

/// A digest of everything of a map a layer depends on, so a replaced map
/// is never answered from its predecessor's layers (FNV-1a).
fn fingerprint(map: &TerrainMap) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bits: u64| {
        for byte in bits.to_le_bytes() {
            h ^= u64::from(byte);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(map.rows as u64);
    eat(map.cols as u64);
    eat(map.cell_m.to_bits());
    map.elevation_m.iter().for_each(|z| eat(z.to_bits()));
    for layer in &map.terrain {
        eat(layer.probability.len() as u64);
        layer.probability.iter().for_each(|p| eat(p.to_bits()));
    }
    h
}

/// The magnitude of the ground's cross slope at `cell` across `heading`
/// (degrees), from the central-difference gradient (one-sided at the
/// map's edge).
fn roll_deg(grid: &ElevationGrid, cell: Cell, heading: usize) -> f64 {
    let h = grid.cell_m();
    let z = |row: usize, col: usize| grid.elevation(Cell { row, col });
    let diff = |lo: usize, hi: usize, at: &dyn Fn(usize) -> f64| {
        (at(hi) - at(lo)) / ((hi - lo) as f64 * h)
    };
    let (r, c) = (cell.row, cell.col);
    let east = if grid.cols() > 1 {
        diff(c.saturating_sub(1), (c + 1).min(grid.cols() - 1), &|k| {
            z(r, k)
        })
    } else {
        0.0
    };
    // Rows run south, y north.
    let north = if grid.rows() > 1 {
        -diff(r.saturating_sub(1), (r + 1).min(grid.rows() - 1), &|k| {
            z(k, c)
        })
    } else {
        0.0
    };
    let (dr, dc) = HEADINGS[heading];
    let (along_east, along_north) = (dc as f64, -dr as f64);
    let norm = along_east.hypot(along_north);
    // The unit vector across the heading, to its left.
    let (across_east, across_north) = (-along_north / norm, along_east / norm);
    (east * across_east + north * across_north)
        .abs()
        .atan()
        .to_degrees()
}

/// Every cell's value of `q`'s layer along each heading, heading-major.
fn layer_values(
    map: &TerrainMap,
    grid: &ElevationGrid,
    curves: &[TerrainCurves],
    q: &LayerQuery,
) -> Vec<f32> {
    let cells = map.rows * map.cols;
    let mut values = vec![f32::NAN; 8 * cells];
    for heading in 0..8 {
        for row in 0..map.rows {
            for col in 0..map.cols {
                let cell = Cell { row, col };
                let Some(edge) = grid.edge(cell, heading) else {
                    continue;
                };
                let value = match q.layer {
                    LayerKind::Pitch => edge.pitch_deg,
                    LayerKind::Roll => roll_deg(grid, cell, heading),
                    kind => {
                        let m = move_outlook(
                            map,
                            curves,
                            &edge,
                            grid.index(edge.to),
                            q.speed_m_s,
                            false,
                        );
                        match kind {
                            LayerKind::Slip => m.slip,
                            LayerKind::PUnsafe => m.p_unsafe,
                            LayerKind::Power => m.power_w,
                            LayerKind::Time => m.seconds_per_m,
                            _ => m.power_w * m.seconds_per_m,
                        }
                    }
                };
                values[heading * cells + grid.index(cell)] = value as f32;
            }
        }
    }
    values
}

impl Service {
    /// One layer of a stored map under mission `id`'s current models, in
    /// the query's window (method.md §13.5).
    #[tracing::instrument(skip_all, fields(mission = id.as_str(), map = q.map.as_str(), layer = q.layer.name()))]
    pub fn map_layer(&self, id: &MissionId, q: &LayerQuery) -> Result<MapLayer, ServiceError> {
        let mission = self.mission(id)?;
        let map = self.map(&q.map)?;
        let (row, col, rows, cols) = place_window(q.window, q.format, map.rows, map.cols)?;
        let grid = ElevationGrid::new(map.rows, map.cols, map.cell_m, map.elevation_m.clone())?;
        let (all, models) = self.whole_layer(id, &mission.features, &map, &grid, q)?;
        let cells = map.rows * map.cols;
        let mut values = Vec::with_capacity(rows * cols);
        for r in row..row + rows {
            for c in col..col + cols {
                let at = r * map.cols + c;
                values.push(match q.heading {
                    HeadingChoice::One(h) => all[h * cells + at],
                    HeadingChoice::Max => (0..8)
                        .map(|h| all[h * cells + at])
                        .filter(|v| !v.is_nan())
                        .fold(f32::NAN, f32::max),
                });
            }
        }
        Ok(MapLayer {
            map: map.name.clone(),
            layer: q.layer,
            heading: q.heading,
            row,
            col,
            rows,
            cols,
            origin_x: map.origin_x + col as f64 * map.cell_m,
            origin_y: map.origin_y - row as f64 * map.cell_m,
            cell_size_m: map.cell_m,
            values,
            models,
        })
    }

    /// The model versions a layer is computed from, one per terrain.
    fn layer_models(
        &self,
        terrains: &[TerrainRef],
        features: &[Feature],
        layer: LayerKind,
    ) -> Result<Vec<TerrainModels>, ServiceError> {
        let mut models = Vec::new();
        for t in terrains {
            let version = |index| {
                self.terrain_model(t, features, index).map(|m| {
                    m.map(|m| match m {
                        TerrainModel::Mission { version, .. } => version,
                        TerrainModel::Domain(r) => r.data_version,
                    })
                })
            };
            let slip_version = version(Index::Slip)?
                .ok_or_else(|| ServiceError::NotReady(format!("{t:?} has no slip model")))?;
            let power_version = version(Index::Power)?;
            if layer.needs_power() && power_version.is_none() {
                return Err(ServiceError::Invalid(format!(
                    "the {} layer needs a power model on every terrain of the map; {} has none",
                    layer.name(),
                    super::routes::describe(t)
                )));
            }
            models.push(TerrainModels {
                terrain: TerrainShareView::of(t, 1.0),
                slip_version,
                power_version,
            });
        }
        Ok(models)
    }

    /// Every cell's value along every heading, from the cache when the
    /// map, the model versions and the settings are those it was computed
    /// from.
    fn whole_layer(
        &self,
        id: &MissionId,
        features: &[Feature],
        map: &TerrainMap,
        grid: &ElevationGrid,
        q: &LayerQuery,
    ) -> Result<(Arc<Vec<f32>>, Vec<TerrainModels>), ServiceError> {
        let terrains = map_terrains(map, id);
        let models = if q.layer.needs_models() {
            require_pitch_only(id, features)?;
            self.layer_models(&terrains, features, q.layer)?
        } else {
            Vec::new()
        };
        let key = LayerKey {
            mission: id.to_string(),
            map: map.name.to_string(),
            map_fingerprint: fingerprint(map),
            layer: q.layer,
            versions: models
                .iter()
                .map(|m| (m.slip_version, m.power_version))
                .collect(),
            y_threshold: q.y_threshold.to_bits(),
            speed_m_s: q.speed_m_s.to_bits(),
            latent: q.noise == Noise::Latent,
        };
        if let Some(values) = self.layers.get(&key) {
            return Ok((values, models));
        }
        let curves = if q.layer.needs_models() {
            self.terrain_curves(
                features,
                &terrains,
                grid,
                CurveRequest {
                    y_threshold: q.y_threshold,
                    noise: q.noise,
                    cvar_alpha: None,
                    power: q.layer.needs_power(),
                },
            )?
        } else {
            Vec::new()
        };
        let values = layer_values(map, grid, &curves, q);
        let values = Arc::new(values);
        self.layers.put(key, values.clone());
        Ok((values, models))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_roll_of_a_plane_is_its_slope_across_the_heading() {
        // Heights rise 0.5 m per 1 m cell eastwards: 26.57 degrees across
        // a north or south heading, none along east or west, and the
        // slope's component across a diagonal.
        let z: Vec<f64> = (0..4)
            .flat_map(|_| (0..5).map(|c| 0.5 * c as f64))
            .collect();
        let grid = ElevationGrid::new(4, 5, 1.0, z).unwrap();
        let at = |row, col, h| roll_deg(&grid, Cell { row, col }, h);
        let full = 0.5f64.atan().to_degrees();
        for cell in [(0, 0), (2, 2), (3, 4)] {
            assert!((at(cell.0, cell.1, 0) - full).abs() < 1e-12);
            assert!((at(cell.0, cell.1, 4) - full).abs() < 1e-12);
            assert!(at(cell.0, cell.1, 2).abs() < 1e-12);
            let diagonal = (0.5 / 2f64.sqrt()).atan().to_degrees();
            assert!((at(cell.0, cell.1, 1) - diagonal).abs() < 1e-12);
        }
    }

    #[test]
    fn the_cache_answers_its_key_and_drops_the_least_recently_used() {
        let key = |mission: &str| LayerKey {
            mission: mission.into(),
            map: "m".into(),
            map_fingerprint: 1,
            layer: LayerKind::Slip,
            versions: vec![(1, None)],
            y_threshold: 0,
            speed_m_s: 0,
            latent: false,
        };
        let cache = LayerCache::default();
        let half = Arc::new(vec![0.0f32; CACHED_LAYER_VALUES / 2]);
        cache.put(key("a"), half.clone());
        cache.put(key("b"), half.clone());
        assert!(cache.get(&key("a")).is_some(), "a used after b");
        let mut other = key("a");
        other.versions = vec![(2, None)];
        assert!(cache.get(&other).is_none(), "a new model version is not a");
        cache.put(key("c"), half);
        assert!(
            cache.get(&key("b")).is_none(),
            "b, least recently used, went"
        );
        assert!(cache.get(&key("a")).is_some() && cache.get(&key("c")).is_some());
    }
}

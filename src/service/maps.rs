//! Maps of the library: stored once, planned on by any mission.

use serde::Serialize;

use crate::domain::MapName;
use crate::domain::terrain_map::{MapTerrain, TerrainMap};

use super::Service;
use super::error::ServiceError;

/// A map as the API shows it: its grid's placement and extent, not its
/// cells.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct MapSummary {
    /// Name.
    pub name: MapName,
    /// What it shows.
    pub description: String,
    /// Rows (north to south).
    pub rows: usize,
    /// Columns (west to east).
    pub cols: usize,
    /// Cell side (m).
    pub cell_size_m: f64,
    /// Map x of the left edge (m).
    pub origin_x: f64,
    /// Map y of the top edge (m).
    pub origin_y: f64,
    /// Lowest height (m).
    pub min_elevation_m: f64,
    /// Highest height (m).
    pub max_elevation_m: f64,
    /// The terrains its cells may be on: library domains by name, and
    /// `null` for the planning mission's own surface.
    pub terrains: Vec<Option<String>>,
}

impl MapSummary {
    fn of(map: &TerrainMap) -> Self {
        let (lo, hi) = map
            .elevation_m
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), z| {
                (lo.min(*z), hi.max(*z))
            });
        Self {
            name: map.name.clone(),
            description: map.description.clone(),
            rows: map.rows,
            cols: map.cols,
            cell_size_m: map.cell_m,
            origin_x: map.origin_x,
            origin_y: map.origin_y,
            min_elevation_m: lo,
            max_elevation_m: hi,
            terrains: if map.terrain.is_empty() {
                vec![None]
            } else {
                map.terrain
                    .iter()
                    .map(|l| match &l.terrain {
                        MapTerrain::Mission => None,
                        MapTerrain::Domain(d) => Some(d.to_string()),
                    })
                    .collect()
            },
        }
    }
}

impl Service {
    /// Creates or replaces a map; every domain it names must be in the
    /// library. Returns its summary and whether it was new.
    #[tracing::instrument(skip_all, fields(map = map.name.as_str()))]
    pub fn put_map(&self, map: TerrainMap) -> Result<(MapSummary, bool), ServiceError> {
        for layer in &map.terrain {
            if let MapTerrain::Domain(d) = &layer.terrain {
                self.domain_record(d.as_str())?;
            }
        }
        let created = self.store.map(map.name.as_str())?.is_none();
        self.store.put_map(&map)?;
        self.store.flush()?;
        tracing::info!(rows = map.rows, cols = map.cols, created, "map stored");
        Ok((MapSummary::of(&map), created))
    }

    /// A map.
    pub fn map(&self, name: &MapName) -> Result<TerrainMap, ServiceError> {
        self.store
            .map(name.as_str())?
            .ok_or_else(|| ServiceError::NotFound(format!("map {name:?}")))
    }

    /// A map's summary.
    pub fn map_summary(&self, name: &MapName) -> Result<MapSummary, ServiceError> {
        Ok(MapSummary::of(&self.map(name)?))
    }

    /// Every map's summary, by name.
    pub fn map_summaries(&self) -> Result<Vec<MapSummary>, ServiceError> {
        let mut out = Vec::new();
        for name in self.store.map_names()? {
            if let Some(map) = self.store.map(&name)? {
                out.push(MapSummary::of(&map));
            }
        }
        Ok(out)
    }

    /// Deletes a map.
    pub fn delete_map(&self, name: &MapName) -> Result<(), ServiceError> {
        if !self.store.delete_map(name.as_str())? {
            return Err(ServiceError::NotFound(format!("map {name:?}")));
        }
        self.store.flush()?;
        Ok(())
    }
}

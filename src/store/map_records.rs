//! The stored shape of a map: its grid flattened row by row, each terrain
//! layer beside it. Decoding parses it again, so a map the domain forbids
//! never leaves the store.

use serde::{Deserialize, Serialize};

use crate::domain::names::MapName;
use crate::domain::terrain_map::{MapDraft, MapTerrain, TerrainLayerDraft, TerrainMap};

use super::records::Record;

/// The tree (sled) and table (PostgreSQL) of maps, keyed by name.
pub(super) const MAPS: &str = "maps";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct MapRecord {
    name: String,
    #[serde(default)]
    description: String,
    origin_x: f64,
    origin_y: f64,
    cell_m: f64,
    cols: usize,
    elevation_m: Vec<f64>,
    #[serde(default)]
    terrain: Vec<TerrainLayerRecord>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct TerrainLayerRecord {
    /// None: the planning mission's own surface.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    domain: Option<String>,
    probability: Vec<f64>,
}

fn rows_of(flat: &[f64], cols: usize) -> Vec<Vec<f64>> {
    flat.chunks(cols.max(1)).map(<[f64]>::to_vec).collect()
}

impl Record for MapRecord {
    type Domain = TerrainMap;

    fn of(m: &TerrainMap) -> Self {
        Self {
            name: m.name.to_string(),
            description: m.description.clone(),
            origin_x: m.origin_x,
            origin_y: m.origin_y,
            cell_m: m.cell_m,
            cols: m.cols,
            elevation_m: m.elevation_m.clone(),
            terrain: m
                .terrain
                .iter()
                .map(|l| TerrainLayerRecord {
                    domain: match &l.terrain {
                        MapTerrain::Mission => None,
                        MapTerrain::Domain(d) => Some(d.to_string()),
                    },
                    probability: l.probability.clone(),
                })
                .collect(),
        }
    }

    fn parse(self) -> Result<TerrainMap, String> {
        let name = MapName::parse("name", &self.name).map_err(|e| e.to_string())?;
        let cols = self.cols;
        MapDraft {
            description: Some(self.description),
            origin_x: self.origin_x,
            origin_y: self.origin_y,
            cell_size_m: self.cell_m,
            elevation_m: rows_of(&self.elevation_m, cols),
            terrain: self
                .terrain
                .into_iter()
                .map(|l| TerrainLayerDraft {
                    domain: l.domain,
                    probability: rows_of(&l.probability, cols),
                })
                .collect(),
        }
        .parse(name)
        .map_err(|e| e.to_string())
    }
}

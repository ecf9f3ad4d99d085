//! The bundled demo map: a crater rim, 96 x 96 cells of 2 m, with gravel
//! and compacted-sand patches of the demo library on the planning
//! mission's own surface (`data/demo/crater_rim.json`, written by
//! `travd demo-data --map`).

use serde::{Deserialize, Serialize};

use crate::domain::terrain_map::{MapDraft, TerrainLayerDraft};

/// Cells along each side.
const SIDE: usize = 96;
/// Cell side (m).
const CELL_M: f64 = 2.0;

/// One terrain layer of the map file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoLayer {
    /// A library domain; none: the planning mission's own surface.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub domain: Option<String>,
    /// Probability per cell, rows from the top.
    pub probability: Vec<Vec<f64>>,
}

/// A map file in the shape `PUT /v1/maps/{name}` takes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoMap {
    /// What it shows.
    pub description: String,
    /// Map x of the left edge (m).
    pub origin_x: f64,
    /// Map y of the top edge (m).
    pub origin_y: f64,
    /// Cell side (m).
    pub cell_size_m: f64,
    /// Heights (m), rows from the top.
    pub elevation_m: Vec<Vec<f64>>,
    /// Terrain layers.
    pub terrain: Vec<DemoLayer>,
}

impl DemoMap {
    /// The draft the service parses.
    pub fn draft(self) -> MapDraft {
        MapDraft {
            description: Some(self.description),
            origin_x: self.origin_x,
            origin_y: self.origin_y,
            cell_size_m: self.cell_size_m,
            elevation_m: self.elevation_m,
            terrain: self
                .terrain
                .into_iter()
                .map(|l| TerrainLayerDraft {
                    domain: l.domain,
                    probability: l.probability,
                })
                .collect(),
        }
    }
}

/// Rounded to the millimetre (and probabilities to 1e-3), so the file is
/// small and reads back exactly.
fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// The crater rim: a ring 7 m high and about 20 m wide at 60 m from the
/// centre, a floor 3 m below the plain inside, one gap in the rim to the
/// south-east; gravel on the rim's northern arc, compacted sand in a patch
/// on the floor, the mission's own surface elsewhere (soft edges between).
pub fn crater_rim() -> DemoMap {
    let centre = (SIDE as f64 - 1.0) / 2.0;
    let cell = |r: usize, c: usize| {
        let (dy, dx) = (r as f64 - centre, c as f64 - centre);
        (dx.hypot(dy) * CELL_M, dy.atan2(dx))
    };
    let elevation = |r: usize, c: usize| {
        let (d, angle) = cell(r, c);
        // The gap: the rim falls away within 0.3 rad of south-east.
        let gap = (-((angle - std::f64::consts::FRAC_PI_4) / 0.3).powi(2)).exp();
        let rim = 7.0 * (-((d - 60.0) / 10.0).powi(2)).exp() * (1.0 - 0.9 * gap);
        let floor = -3.0 / (1.0 + ((d - 50.0) / 4.0).exp());
        round3(rim + floor)
    };
    let logistic = |x: f64| 1.0 / (1.0 + (-x).exp());
    let gravel = |r: usize, c: usize| {
        let (d, angle) = cell(r, c);
        // North is negative dy: angles near -pi/2.
        let north = (-((angle + std::f64::consts::FRAC_PI_2) / 0.9).powi(2)).exp();
        round3(0.9 * north * logistic((12.0 - (d - 60.0).abs()) / 3.0))
    };
    let sand = |r: usize, c: usize| {
        let (dy, dx) = (r as f64 - centre - 8.0, c as f64 - centre + 10.0);
        let d = dx.hypot(dy) * CELL_M;
        round3((0.8 * logistic((18.0 - d) / 3.0)).min(1.0 - gravel(r, c)))
    };
    let grid = |f: &dyn Fn(usize, usize) -> f64| -> Vec<Vec<f64>> {
        (0..SIDE)
            .map(|r| (0..SIDE).map(|c| f(r, c)).collect())
            .collect()
    };
    let own = |r: usize, c: usize| round3(1.0 - gravel(r, c) - sand(r, c));
    DemoMap {
        description: "synthetic crater rim: a ring 7 m high with a gap to the south-east, gravel on its northern arc, compacted sand on the floor (travd demo-data --map)".into(),
        origin_x: 0.0,
        origin_y: SIDE as f64 * CELL_M,
        cell_size_m: CELL_M,
        elevation_m: grid(&elevation),
        terrain: vec![
            DemoLayer {
                domain: Some("gravel".into()),
                probability: grid(&gravel),
            },
            DemoLayer {
                domain: Some("compacted_sand".into()),
                probability: grid(&sand),
            },
            DemoLayer {
                domain: None,
                probability: grid(&own),
            },
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::MapName;

    #[test]
    fn the_bundled_map_is_the_generators_and_parses() {
        let bundled: DemoMap =
            serde_json::from_str(include_str!("../../data/demo/crater_rim.json")).unwrap();
        assert_eq!(bundled, crater_rim(), "run travd demo-data --map");
        let map = bundled
            .draft()
            .parse(MapName::parse("name", "crater_rim").unwrap())
            .unwrap();
        assert_eq!((map.rows, map.cols), (SIDE, SIDE));
        let highest = map.elevation_m.iter().copied().fold(f64::MIN, f64::max);
        assert!((6.0..=7.0).contains(&highest), "{highest}");
    }
}

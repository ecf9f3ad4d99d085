//! A map layer's window as JSON answers it.

use serde::Serialize;

use crate::domain::MapName;
use crate::domain::map_layer::HeadingChoice;

use super::map_layers::MapLayer;
use super::route_views::TerrainModels;

/// A window of one layer of a map under a mission's current models.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct MapLayerView {
    /// The map.
    pub map: MapName,
    /// `pitch`, `roll`, `slip`, `p_unsafe`, `power`, `time` or `energy`.
    pub layer: &'static str,
    /// The unit of the values.
    pub unit: &'static str,
    /// The heading of the move shown, 0 (north) to 7 clockwise; `null`:
    /// the largest value over the cell's moves.
    pub heading: Option<usize>,
    /// The window's top row on the map.
    pub row: usize,
    /// Its left column.
    pub col: usize,
    /// Its rows.
    pub rows: usize,
    /// Its columns.
    pub cols: usize,
    /// Map x of its left edge (m).
    pub origin_x: f64,
    /// Map y of its top edge (m).
    pub origin_y: f64,
    /// Cell side (m).
    pub cell_size_m: f64,
    /// The least finite value; `null`: none.
    pub min: Option<f32>,
    /// The greatest finite value; `null`: none.
    pub max: Option<f32>,
    /// Values, rows from the top: `null` where the cell has no such move
    /// (off the map) or it cannot be driven (time and energy infinite).
    #[schema(value_type = Vec<Vec<Option<f64>>>)]
    pub values: Vec<Vec<Option<f32>>>,
    /// The model versions that answered, one per terrain of the map
    /// (none for pitch and roll).
    pub models: Vec<TerrainModels>,
}

impl MapLayerView {
    /// The view of `layer`.
    pub fn of(layer: MapLayer) -> Self {
        let range = layer.range();
        Self {
            layer: layer.layer.name(),
            unit: layer.layer.unit(),
            heading: match layer.heading {
                HeadingChoice::One(h) => Some(h),
                HeadingChoice::Max => None,
            },
            row: layer.row,
            col: layer.col,
            rows: layer.rows,
            cols: layer.cols,
            origin_x: layer.origin_x,
            origin_y: layer.origin_y,
            cell_size_m: layer.cell_size_m,
            min: range.map(|r| r.0),
            max: range.map(|r| r.1),
            values: layer
                .values
                .chunks(layer.cols.max(1))
                .map(|row| row.iter().map(|v| v.is_finite().then_some(*v)).collect())
                .collect(),
            models: layer.models,
            map: layer.map,
        }
    }
}

/// A layer in the format its query asked for.
#[derive(Debug, Clone, PartialEq)]
pub enum LayerAnswer {
    /// Values as JSON.
    Json(Box<MapLayerView>),
    /// A PNG or GeoTIFF.
    Image {
        /// Its media type.
        media_type: &'static str,
        /// Its bytes.
        bytes: Vec<u8>,
    },
}

impl super::Service {
    /// One layer of a map under mission `id`'s current models, encoded as
    /// the query asks (method.md §13.5).
    pub fn map_layer_answer(
        &self,
        id: &crate::domain::MissionId,
        q: &crate::domain::map_layer::LayerQuery,
    ) -> Result<LayerAnswer, super::ServiceError> {
        use crate::domain::map_layer::LayerFormat;
        let layer = self.map_layer(id, q)?;
        Ok(match q.format {
            LayerFormat::Json => LayerAnswer::Json(Box::new(MapLayerView::of(layer))),
            LayerFormat::Png => LayerAnswer::Image {
                media_type: q.format.media_type(),
                bytes: super::layer_images::layer_png(&layer)?,
            },
            LayerFormat::Geotiff => LayerAnswer::Image {
                media_type: q.format.media_type(),
                bytes: super::layer_images::layer_geotiff(&layer)?,
            },
        })
    }
}

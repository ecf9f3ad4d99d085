//! `GET /v1/missions/{id}/maps/{name}/layers/{layer}`: a map's layer
//! under a mission's current models (method.md §13.5), as JSON, a PNG
//! heat map or a GeoTIFF.

use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::blocking;
use super::error::ApiError;
use super::extract::{ApiPath, ApiQuery};
use super::openapi::{Conflicts, Refusals};
use crate::api::parse;
use crate::domain::map_layer::LayerDraft;
use crate::service::layer_views::{LayerAnswer, MapLayerView};
use crate::service::{Service, ServiceError};

type AppState = State<Arc<Service>>;

/// The layer operation, documented by its `#[utoipa::path]`.
pub fn routes() -> OpenApiRouter<Arc<Service>> {
    OpenApiRouter::new().routes(routes!(map_layer))
}

/// `?heading=2&format=png&y_threshold=0.3&speed_m_s=0.05&row=0&col=0&rows=64&cols=64`;
/// what is left out takes its default.
#[derive(Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
struct LayerParams {
    /// The move shown: 0 (north) to 7, clockwise; left out: the largest
    /// value over the cell's moves.
    #[param(nullable = false, minimum = 0, maximum = 7)]
    heading: Option<u64>,
    /// `json` (default), `png` (a heat map with its legend) or `geotiff`
    /// (one float band, NaN where a cell has no value).
    #[param(nullable = false, pattern = "^(json|png|geotiff)$")]
    format: Option<String>,
    /// The slip a climb must not reach, for `p_unsafe` (default 0.6).
    #[param(nullable = false)]
    y_threshold: Option<f64>,
    /// Commanded speed for `time` and `energy` (m/s, default 0.05).
    #[param(nullable = false, exclusive_minimum = 0.0, maximum = 50.0)]
    speed_m_s: Option<f64>,
    /// `observed` (default) or `latent`.
    #[param(nullable = false, pattern = "^(observed|latent)$")]
    noise: Option<String>,
    /// The window's top row (default 0).
    #[param(nullable = false, minimum = 0, maximum = 1024)]
    row: Option<u64>,
    /// The window's left column (default 0).
    #[param(nullable = false, minimum = 0, maximum = 1024)]
    col: Option<u64>,
    /// The window's rows (default: to the map's last; a JSON window holds
    /// at most 65,536 cells).
    #[param(nullable = false, minimum = 1, maximum = 1024)]
    rows: Option<u64>,
    /// The window's columns (default: to the map's last).
    #[param(nullable = false, minimum = 1, maximum = 1024)]
    cols: Option<u64>,
}

/// One layer of a map under the mission's current models: for each cell,
/// the move leaving it along a heading (or the largest over its moves)
/// priced as the planner prices it: `pitch` and `roll` (degrees),
/// `slip` (median), `p_unsafe` (P(slip >= y_threshold)), `power` (median,
/// W), `time` (s per metre) and `energy` (J per metre). Kept per map and
/// model version, so a new model version is answered by new values.
#[utoipa::path(get, path = "/v1/missions/{id}/maps/{name}/layers/{layer}", tag = "missions",
    operation_id = "getMapLayer", security(("bearer" = ["read"])),
    params(("id" = crate::domain::MissionId, Path, description = "Mission id"),
        ("name" = crate::domain::MapName, Path, description = "Map name"),
        ("layer" = String, Path, description = "pitch, roll, slip, p_unsafe, power, time or energy",
            pattern = "^(pitch|roll|slip|p_unsafe|power|time|energy)$"),
        LayerParams),
    responses((status = 200, description = "The layer's window", content(
            (MapLayerView = "application/json"),
            (String = "image/png"),
            (String = "image/tiff"))),
        Refusals, Conflicts))]
async fn map_layer(
    State(s): AppState,
    ApiPath((id, name, layer)): ApiPath<(String, String, String)>,
    ApiQuery(p): ApiQuery<LayerParams>,
) -> Result<Response, ApiError> {
    let id = parse::mission_id(&id)?;
    let name = parse::map_name(&name)?;
    let query = LayerDraft {
        map: name.to_string(),
        layer,
        heading: p.heading,
        y_threshold: p.y_threshold,
        speed_m_s: p.speed_m_s,
        noise: p.noise,
        format: p.format,
        row: p.row,
        col: p.col,
        rows: p.rows,
        cols: p.cols,
    }
    .parse()
    .map_err(ServiceError::from)?;
    Ok(
        match blocking(&s, move |s| s.map_layer_answer(&id, &query)).await? {
            LayerAnswer::Json(view) => Json(view).into_response(),
            LayerAnswer::Image { media_type, bytes } => {
                ([(header::CONTENT_TYPE, media_type)], bytes).into_response()
            }
        },
    )
}

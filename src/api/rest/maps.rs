//! `/v1/maps`: maps of the library (an elevation grid and its terrain
//! layers), and `POST /v1/missions/{id}/plan`, a route planned on one
//! within a risk budget (method.md §13).

use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, header};
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::admission::{ASCII_GRID, GEOTIFF};
use super::blocking;
use super::body::{RawBody, whole_number};
use super::bounded::decode_json;
use super::error::ApiError;
use super::extract::ApiPath;
use super::openapi::{BodyRefusals, Conflicts, ExtrapolationRefusal, Refusals};
use crate::api::parse;
use crate::domain::geotiff::parse_geotiff;
use crate::domain::plan::PlanDraft;
use crate::domain::route::SettingsDraft;
use crate::domain::terrain_map::{MapDraft, TerrainLayerDraft, parse_esri_ascii};
use crate::service::maps::MapSummary;
use crate::service::plan_views::PlanAnswer;
use crate::service::{Service, ServiceError};

type AppState = State<Arc<Service>>;

/// The maps' operations and planning, documented by their
/// `#[utoipa::path]`.
pub fn routes() -> OpenApiRouter<Arc<Service>> {
    OpenApiRouter::new()
        .routes(routes!(list_maps))
        .routes(routes!(put_map, get_map, delete_map))
        .routes(routes!(plan))
}

/// One terrain's probability in every cell.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct TerrainLayerBody {
    /// A library domain; left out: the planning mission's own surface.
    #[serde(default)]
    domain: Option<String>,
    /// Probability per cell, rows from the top (north), each in [0, 1];
    /// the layers sum to 1 in every cell.
    probability: Vec<Vec<f64>>,
}

/// `PUT /v1/maps/{name}` as JSON.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct MapBody {
    /// What the map shows.
    #[serde(default)]
    #[schema(max_length = 2000)]
    description: Option<String>,
    /// Map x of the grid's left edge (m).
    origin_x: f64,
    /// Map y of the grid's top edge (m); y grows north.
    origin_y: f64,
    /// Cell side (m).
    #[schema(exclusive_minimum = 0.0, maximum = 10000.0)]
    cell_size_m: f64,
    /// Heights (m), rows from the top, 2 to 1024 rows of 2 to 1024 cells.
    #[schema(min_items = 2, max_items = 1024)]
    elevation_m: Vec<Vec<f64>>,
    /// The terrains cells may be on (left out: every cell is the planning
    /// mission's surface).
    #[serde(default)]
    #[schema(max_items = 8)]
    terrain: Vec<TerrainLayerBody>,
}

/// The map's draft from a JSON body, an ESRI ASCII grid sent as
/// [`ASCII_GRID`] or a GeoTIFF sent as [`GEOTIFF`].
fn map_draft(headers: &HeaderMap, body: &[u8]) -> Result<MapDraft, ApiError> {
    let media = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default();
    if media.starts_with(GEOTIFF) {
        return Ok(parse_geotiff(body).map_err(ServiceError::from)?);
    }
    if media.starts_with(ASCII_GRID) {
        let text = std::str::from_utf8(body)
            .map_err(|e| ApiError(ServiceError::Invalid(format!("the grid is not UTF-8: {e}"))))?;
        return Ok(parse_esri_ascii(text).map_err(ServiceError::from)?);
    }
    let m: MapBody = decode_json(
        body,
        "body is not a map {\"origin_x\", \"origin_y\", \"cell_size_m\", \"elevation_m\": [[...]]} (or send an ESRI ASCII grid as text/x-ascii-grid)",
    )?;
    Ok(MapDraft {
        description: m.description,
        origin_x: m.origin_x,
        origin_y: m.origin_y,
        cell_size_m: m.cell_size_m,
        elevation_m: m.elevation_m,
        terrain: m
            .terrain
            .into_iter()
            .map(|l| TerrainLayerDraft {
                domain: l.domain,
                probability: l.probability,
            })
            .collect(),
    })
}

/// List the library's maps.
#[utoipa::path(get, path = "/v1/maps", tag = "maps", operation_id = "listMaps",
    security(("bearer" = ["read"])),
    responses((status = 200, description = "Every map", body = Vec<MapSummary>), Refusals))]
async fn list_maps(State(s): AppState) -> Result<Json<Vec<MapSummary>>, ApiError> {
    Ok(Json(blocking(&s, |s| s.map_summaries()).await?))
}

/// Create or replace a map: JSON, an ESRI ASCII grid (`ncols`, `nrows`,
/// `xllcorner`/`xllcenter`, `yllcorner`/`yllcenter`, `cellsize`, optional
/// `NODATA_value`, then the heights row by row from the top) as
/// `text/x-ascii-grid`, or a single-band GeoTIFF placed by its tie point
/// and pixel scale (square cells, north up) as `image/tiff`. Every cell
/// needs a height.
#[utoipa::path(put, path = "/v1/maps/{name}", tag = "maps", operation_id = "putMap",
    security(("bearer" = ["admin"])),
    params(("name" = crate::domain::MapName, Path, description = "Map name")),
    request_body(content(
        (MapBody = "application/json"),
        (String = "text/x-ascii-grid", example = "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n0 0.1 0.2\n0 0.1 0.2\n"),
        (String = "image/tiff"))),
    responses((status = 200, description = "Replaced", body = MapSummary),
        (status = 201, description = "Created", body = MapSummary),
        Refusals, BodyRefusals, Conflicts))]
async fn put_map(
    State(s): AppState,
    ApiPath(name): ApiPath<String>,
    headers: HeaderMap,
    RawBody(body): RawBody,
) -> Result<(StatusCode, Json<MapSummary>), ApiError> {
    let name = parse::map_name(&name)?;
    let map = map_draft(&headers, &body)?
        .parse(name)
        .map_err(ServiceError::from)?;
    let (summary, created) = blocking(&s, move |s| s.put_map(map)).await?;
    let status = if created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((status, Json(summary)))
}

/// A map's placement, size and terrains.
#[utoipa::path(get, path = "/v1/maps/{name}", tag = "maps", operation_id = "getMap",
    security(("bearer" = ["read"])),
    params(("name" = crate::domain::MapName, Path, description = "Map name")),
    responses((status = 200, description = "The map", body = MapSummary), Refusals))]
async fn get_map(
    State(s): AppState,
    ApiPath(name): ApiPath<String>,
) -> Result<Json<MapSummary>, ApiError> {
    let name = parse::map_name(&name)?;
    Ok(Json(blocking(&s, move |s| s.map_summary(&name)).await?))
}

/// Delete a map.
#[utoipa::path(delete, path = "/v1/maps/{name}", tag = "maps", operation_id = "deleteMap",
    security(("bearer" = ["admin"])),
    params(("name" = crate::domain::MapName, Path, description = "Map name")),
    responses((status = 204, description = "Deleted"), Refusals))]
async fn delete_map(
    State(s): AppState,
    ApiPath(name): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    let name = parse::map_name(&name)?;
    blocking(&s, move |s| s.delete_map(&name)).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// `POST /v1/missions/{id}/plan`; what is left out takes its default.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct PlanRequest {
    /// The map to plan on.
    #[schema(value_type = crate::domain::MapName)]
    map: String,
    /// Start (x, y) in map coordinates (m).
    #[schema(value_type = Vec<f64>, min_items = 2, max_items = 2)]
    start: [f64; 2],
    /// Goal (x, y) in map coordinates (m).
    #[schema(value_type = Vec<f64>, min_items = 2, max_items = 2)]
    goal: [f64; 2],
    /// The most the route's joint P(some climb's slip reaches
    /// y_threshold) may be (default 0.05).
    #[serde(default)]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    max_p_unsafe: Option<f64>,
    /// `time` (default: the route's median time) or `energy` (its median
    /// energy; needs power models).
    #[serde(default)]
    #[schema(pattern = "^(time|energy)$")]
    objective: Option<String>,
    /// `endo2023`: plan as Endo et al. (ICRA 2023) do, by each move's
    /// CVaR time with moves independent and no risk budget, for
    /// comparison; the answer is judged as travd's are.
    #[serde(default)]
    #[schema(pattern = "^endo2023$")]
    baseline: Option<String>,
    /// The CVaR level of the route's time and of `endo2023`'s move cost
    /// (default 0.9).
    #[serde(default)]
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 1.0)]
    cvar_alpha: Option<f64>,
    /// Commanded speed (m/s).
    #[schema(exclusive_minimum = 0.0, maximum = 50.0)]
    speed_m_s: f64,
    /// Slip no climb may reach (default 0.6).
    #[serde(default)]
    y_threshold: Option<f64>,
    /// Monte Carlo draws of each route evaluated (default 20,000).
    #[serde(default)]
    #[schema(value_type = Option<u64>, minimum = 1, maximum = 200000)]
    samples: Option<serde_json::Number>,
    /// Seed of the draws (default 0).
    #[serde(default)]
    #[schema(value_type = Option<u64>, maximum = 9007199254740991_u64)]
    seed: Option<serde_json::Number>,
    /// `observed` (default) or `latent`.
    #[serde(default)]
    #[schema(pattern = "^(observed|latent)$")]
    noise: Option<String>,
    /// `answer` (default: extrapolated legs are flagged) or `refuse`.
    #[serde(default)]
    #[schema(pattern = "^(answer|refuse)$")]
    on_extrapolation: Option<String>,
}

/// Plan a route on a map: the least median time (or energy) among paths
/// whose joint P(some climb's slip reaches y_threshold), by the route's
/// joint predictive, is within the budget (method.md §13). The answer has
/// the path (GeoJSON), its legs as `route` takes them, its evaluation,
/// and the cost-risk front of every path tried; `within_budget: false`
/// answers the safest path found when none met the budget.
#[utoipa::path(post, path = "/v1/missions/{id}/plan", tag = "missions",
    operation_id = "planRoute", security(("bearer" = ["read"])),
    params(("id" = crate::domain::MissionId, Path, description = "Mission id")),
    request_body = PlanRequest,
    responses((status = 200, description = "The plan", body = PlanAnswer),
        Refusals, BodyRefusals, Conflicts, ExtrapolationRefusal))]
async fn plan(
    State(s): AppState,
    ApiPath(id): ApiPath<String>,
    super::body::ApiJson(r): super::body::ApiJson<PlanRequest>,
) -> Result<Json<PlanAnswer>, ApiError> {
    let id = parse::mission_id(&id)?;
    let whole =
        |field: &str, n: Option<serde_json::Number>| n.map(|n| whole_number(field, &n)).transpose();
    let samples = whole("samples", r.samples).map_err(ServiceError::from)?;
    let seed = whole("seed", r.seed).map_err(ServiceError::from)?;
    let query = PlanDraft {
        map: r.map,
        start: (r.start[0], r.start[1]),
        goal: (r.goal[0], r.goal[1]),
        max_p_unsafe: r.max_p_unsafe,
        objective: r.objective,
        baseline: r.baseline,
        settings: SettingsDraft {
            speed_m_s: r.speed_m_s,
            y_threshold: r.y_threshold,
            energy_budget_j: None,
            cvar_alpha: r.cvar_alpha,
            samples,
            seed,
            noise: r.noise,
            on_extrapolation: r.on_extrapolation,
        },
    }
    .parse()
    .map_err(ServiceError::from)?;
    Ok(Json(blocking(&s, move |s| s.plan(&id, &query)).await?))
}

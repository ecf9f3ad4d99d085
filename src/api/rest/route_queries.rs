//! `POST /v1/missions/{id}/route`: a route's risk, time and energy
//! (method.md §11). The body is parsed into [`RouteDraft`] and from there
//! into the domain's route query; nothing here knows its limits but the
//! array bounds the decoder enforces.

use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use axum::http::HeaderMap;
use serde::Deserialize;

use super::blocking;
use super::body::whole_number;
use super::bounded::{Bounded, Capped};
use super::error::ApiError;
use super::extract::ApiPath;
use super::openapi::{BodyRefusals, Conflicts, ExtrapolationRefusal, Refusals};
use super::warning::extrapolation_warning;
use crate::api::parse;
use crate::domain::FieldError;
use crate::domain::route::{
    MAX_COMPARED_ROUTES, MAX_ROUTE_NAME_CHARS, MAX_ROUTE_SAMPLES, MAX_ROUTE_SEGMENTS,
    MAX_ROUTE_WORK, MAX_SEGMENT_LENGTH_M, MAX_SPEED_M_S, MAX_TERRAIN_CHOICES, RouteDraft,
    SegmentDraft, SettingsDraft, TerrainDraft, parse_comparison,
};
use crate::service::{RouteAnswer, RouteComparison, Service, ServiceError};

/// One terrain a segment may be on: name exactly one of `domain` and
/// `mission`.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct TerrainEntry {
    /// A library domain: its reference GPR predicts the segment.
    #[serde(default)]
    domain: Option<String>,
    /// A mission: its model predicts the segment.
    #[serde(default)]
    mission: Option<String>,
    /// Probability (a terrain classifier's); may be left out when it is
    /// the segment's only terrain.
    #[serde(default)]
    #[schema(minimum = 0.0, maximum = 1.0)]
    probability: Option<f64>,
}

/// One leg of the route.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct SegmentEntry {
    /// Length driven (m).
    #[schema(exclusive_minimum = 0.0, maximum = 100000.0)]
    length_m: f64,
    /// Pitch (degrees); negative is a descent.
    #[schema(minimum = -90.0, maximum = 90.0)]
    pitch_deg: f64,
    /// Roll (degrees): refused until missions model it.
    #[serde(default)]
    roll_deg: Option<f64>,
    /// Roughness (m): refused until missions model it.
    #[serde(default)]
    roughness_m: Option<f64>,
    /// The terrains it may be on, with probabilities summing to 1 (left
    /// out: the mission's own surface).
    #[serde(default)]
    #[schema(value_type = Option<Vec<TerrainEntry>>, max_items = 8)]
    terrain: Option<Capped<TerrainEntry, MAX_TERRAIN_CHOICES>>,
}

/// `POST /v1/missions/{id}/route`; what is left out takes its default.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct RouteRequest {
    /// The route's name in a comparison (default "route <i>"; ignored by
    /// `/route`).
    #[serde(default)]
    #[schema(min_length = 1, max_length = 200)]
    name: Option<String>,
    /// The legs in driving order (1-500).
    #[schema(value_type = Vec<SegmentEntry>, min_items = 1, max_items = 500)]
    segments: Bounded<SegmentEntry, MAX_ROUTE_SEGMENTS>,
    /// Commanded speed (m/s).
    #[schema(exclusive_minimum = 0.0, maximum = 50.0)]
    speed_m_s: f64,
    /// Slip no climb may reach (default 0.6).
    #[serde(default)]
    y_threshold: Option<f64>,
    /// Energy the route may use (J); the answer gives P(over budget).
    #[serde(default)]
    #[schema(exclusive_minimum = 0.0)]
    energy_budget_j: Option<f64>,
    /// CVaR level of the route's time (default 0.9: the worst 10%).
    #[serde(default)]
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 1.0)]
    cvar_alpha: Option<f64>,
    /// Monte Carlo draws (default 20,000; segments x samples at most
    /// 10,000,000).
    #[serde(default)]
    #[schema(value_type = Option<u64>, minimum = 1, maximum = 200000)]
    samples: Option<serde_json::Number>,
    /// Seed of the draws (default 0).
    #[serde(default)]
    #[schema(value_type = Option<u64>, maximum = 9007199254740991_u64)]
    seed: Option<serde_json::Number>,
    /// `observed` (default: each segment's slip and power an observation,
    /// noise included, as the point risk) or `latent`.
    #[serde(default)]
    #[schema(pattern = "^(observed|latent)$")]
    noise: Option<String>,
    /// `answer` (default: extrapolated segments are flagged and listed) or
    /// `refuse` (422 naming the first extrapolated segment).
    #[serde(default)]
    #[schema(pattern = "^(answer|refuse)$")]
    on_extrapolation: Option<String>,
}

impl RouteRequest {
    fn draft(self) -> Result<RouteDraft, FieldError> {
        Ok(self.named()?.1)
    }

    /// The name and the draft; the draws and the seed whole numbers (JSON
    /// Schema's integers include `347.0`).
    fn named(self) -> Result<(Option<String>, RouteDraft), FieldError> {
        let whole = |field: &str, n: Option<serde_json::Number>| {
            n.map(|n| whole_number(field, &n)).transpose()
        };
        let samples = whole("samples", self.samples)?;
        let seed = whole("seed", self.seed)?;
        Ok((
            self.name,
            RouteDraft {
                segments: self
                    .segments
                    .0
                    .into_iter()
                    .map(|s| SegmentDraft {
                        length_m: s.length_m,
                        pitch_deg: s.pitch_deg,
                        roll_deg: s.roll_deg,
                        roughness_m: s.roughness_m,
                        terrain: s
                            .terrain
                            .map(|t| t.0)
                            .unwrap_or_default()
                            .into_iter()
                            .map(|t| TerrainDraft {
                                domain: t.domain,
                                mission: t.mission,
                                probability: t.probability,
                            })
                            .collect(),
                    })
                    .collect(),
                settings: SettingsDraft {
                    speed_m_s: self.speed_m_s,
                    y_threshold: self.y_threshold,
                    energy_budget_j: self.energy_budget_j,
                    cvar_alpha: self.cvar_alpha,
                    samples,
                    seed,
                    noise: self.noise,
                    on_extrapolation: self.on_extrapolation,
                },
            },
        ))
    }
}

// The schema attributes above take literals; this keeps them the domain's.
const _: () = assert!(
    MAX_ROUTE_SAMPLES == 200_000
        && MAX_ROUTE_SEGMENTS == 500
        && MAX_TERRAIN_CHOICES == 8
        && MAX_SEGMENT_LENGTH_M == 100_000.0
        && MAX_SPEED_M_S == 50.0
        && MAX_ROUTE_WORK == 10_000_000
        && MAX_COMPARED_ROUTES == 16
        && MAX_ROUTE_NAME_CHARS == 200
);

/// The probability that no climb of the route reaches `y_threshold`, from
/// the joint predictive over all its segments (nearby slopes' errors move
/// together), with each segment's slip, power, time and energy, the
/// route's total time and energy, the CVaR of its time and the chance of
/// exceeding an energy budget (method.md §11).
#[utoipa::path(post, path = "/v1/missions/{id}/route", tag = "missions",
    operation_id = "evaluateRoute", security(("bearer" = ["read"])),
    params(("id" = crate::domain::MissionId, Path, description = "Mission id")),
    request_body = RouteRequest,
    responses((status = 200, description = "The route's answer", body = RouteAnswer),
        Refusals, BodyRefusals, Conflicts, ExtrapolationRefusal))]
pub(super) async fn evaluate_route(
    State(s): State<Arc<Service>>,
    ApiPath(id): ApiPath<String>,
    super::body::ApiJson(r): super::body::ApiJson<RouteRequest>,
) -> Result<(HeaderMap, Json<RouteAnswer>), ApiError> {
    let id = parse::mission_id(&id)?;
    let query = r
        .draft()
        .and_then(RouteDraft::parse)
        .map_err(ServiceError::from)?;
    let answer = blocking(&s, move |s| s.evaluate_route(&id, &query)).await?;
    Ok((
        extrapolation_warning("segments", &answer.extrapolated_segments),
        Json(answer),
    ))
}

/// `POST /v1/missions/{id}/routes:compare`.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct CompareRequest {
    /// The routes (1-16), each as `/route` takes it, with an optional name.
    #[schema(value_type = Vec<RouteRequest>, min_items = 1, max_items = 16)]
    routes: Bounded<RouteRequest, MAX_COMPARED_ROUTES>,
}

/// Several routes, each evaluated as `/route` evaluates it, ranked by risk
/// (P(some climb reaches y_threshold)), then median energy, then median
/// time. Their segment draws together are bounded as one route's.
#[utoipa::path(post, path = "/v1/missions/{id}/routes:compare", tag = "missions",
    operation_id = "compareRoutes", security(("bearer" = ["read"])),
    params(("id" = crate::domain::MissionId, Path, description = "Mission id")),
    request_body = CompareRequest,
    responses((status = 200, description = "The ranking and every route's answer", body = RouteComparison),
        Refusals, BodyRefusals, Conflicts, ExtrapolationRefusal))]
pub(super) async fn compare_routes(
    State(s): State<Arc<Service>>,
    ApiPath(id): ApiPath<String>,
    super::body::ApiJson(r): super::body::ApiJson<CompareRequest>,
) -> Result<Json<RouteComparison>, ApiError> {
    let id = parse::mission_id(&id)?;
    let named = r
        .routes
        .0
        .into_iter()
        .enumerate()
        .map(|(i, route)| route.named().map_err(|e| e.within(&format!("routes[{i}]"))))
        .collect::<Result<_, _>>()
        .map_err(ServiceError::from)?;
    let routes = parse_comparison(named).map_err(ServiceError::from)?;
    Ok(Json(
        blocking(&s, move |s| s.compare_routes(&id, &routes)).await?,
    ))
}

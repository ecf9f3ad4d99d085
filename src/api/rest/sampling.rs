//! `POST /v1/missions/{id}/next-samples`: where the mission should sample
//! next (method.md §14). The body is parsed into [`SamplingDraft`] and
//! from there into the domain's query; nothing here knows its limits but
//! the array bounds the decoder enforces.

use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::blocking;
use super::body::{ApiJson, whole_number};
use super::bounded::{Bounded, Capped};
use super::error::ApiError;
use super::extract::ApiPath;
use super::openapi::{BodyRefusals, Conflicts, Refusals};
use crate::api::parse;
use crate::domain::query::MAX_POINT_COORDINATES;
use crate::domain::sampling::{
    MAX_INTEREST_POINTS, MAX_SAMPLING_CANDIDATES, MAX_SUGGESTIONS, SamplingDraft,
};
use crate::service::sampling_views::SamplingAdvice;
use crate::service::{Service, ServiceError};

/// The advisor's operation, documented by its `#[utoipa::path]`.
pub fn routes() -> OpenApiRouter<Arc<Service>> {
    OpenApiRouter::new().routes(routes!(next_samples))
}

/// Pitches from `from` to `to` every `step` degrees.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct SlopeRangeBody {
    /// First pitch (degrees).
    #[schema(minimum = -90.0, maximum = 90.0)]
    from: f64,
    /// Last pitch (degrees), at least `from`.
    #[schema(minimum = -90.0, maximum = 90.0)]
    to: f64,
    /// Step (degrees).
    #[schema(exclusive_minimum = 0.0)]
    step: f64,
}

impl SlopeRangeBody {
    fn triple(self) -> (f64, f64, f64) {
        (self.from, self.to, self.step)
    }
}

type CandidatePoints = Bounded<Capped<f64, MAX_POINT_COORDINATES>, MAX_SAMPLING_CANDIDATES>;
type InterestPoints = Bounded<Capped<f64, MAX_POINT_COORDINATES>, MAX_INTEREST_POINTS>;

fn points<const N: usize>(p: Bounded<Capped<f64, MAX_POINT_COORDINATES>, N>) -> Vec<Vec<f64>> {
    p.0.into_iter().map(|p| p.0).collect()
}

/// `POST /v1/missions/{id}/next-samples`; what is left out takes its
/// default. Give the candidates as `candidate_slopes` or
/// `candidate_points`, and the inputs of interest likewise (default: 10 to
/// 30 degrees every degree).
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct SamplingRequest {
    /// The index the samples are to teach.
    #[schema(value_type = crate::samples::Index)]
    index: String,
    /// Candidate pitches; roll and roughness held at `roll_deg` and
    /// `roughness_m`.
    #[serde(default)]
    candidate_slopes: Option<SlopeRangeBody>,
    /// Candidate inputs, one value per mission feature each.
    #[serde(default)]
    #[schema(value_type = Option<Vec<Vec<f64>>>, max_items = 200)]
    candidate_points: Option<CandidatePoints>,
    /// Pitches where the mission needs the model to be right (default 10
    /// to 30 every degree).
    #[serde(default)]
    interest_slopes: Option<SlopeRangeBody>,
    /// Inputs where the mission needs the model to be right.
    #[serde(default)]
    #[schema(value_type = Option<Vec<Vec<f64>>>, max_items = 50)]
    interest_points: Option<InterestPoints>,
    /// Roll held along the slope ranges (degrees; default 0), for a
    /// mission that models roll.
    #[serde(default)]
    roll_deg: Option<f64>,
    /// Roughness held along the slope ranges (m; default 0), for a
    /// mission that models it.
    #[serde(default)]
    roughness_m: Option<f64>,
    /// The most a candidate's own P(y >= y_threshold) may be for it to be
    /// suggested (default 0.05).
    #[serde(default)]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    max_p_unsafe: Option<f64>,
    /// Threshold of that probability (default: the index's own, 0.6 for
    /// slip; power has none).
    #[serde(default)]
    y_threshold: Option<f64>,
    /// How many suggestions (default 1).
    #[serde(default)]
    #[schema(value_type = Option<u64>, minimum = 1, maximum = 20)]
    count: Option<serde_json::Number>,
}

/// Where to sample next: among the candidates the current model thinks
/// safe, the inputs whose sample is expected to teach it the most: the
/// information it carries about which sources hold, plus the share of the
/// predictive variance it removes at the inputs of interest (method.md
/// §14). With `count` above 1, each pick is scored after the picks before
/// it, so a batch spreads out.
#[utoipa::path(post, path = "/v1/missions/{id}/next-samples", tag = "missions",
    operation_id = "suggestSamples", security(("bearer" = ["read"])),
    params(("id" = crate::domain::MissionId, Path, description = "Mission id")),
    request_body = SamplingRequest,
    responses((status = 200, description = "The suggestions, best first", body = SamplingAdvice),
        Refusals, BodyRefusals, Conflicts))]
async fn next_samples(
    State(s): State<Arc<Service>>,
    ApiPath(id): ApiPath<String>,
    ApiJson(r): ApiJson<SamplingRequest>,
) -> Result<Json<SamplingAdvice>, ApiError> {
    let (id, index) = (parse::mission_id(&id)?, parse::index(&r.index)?);
    let count = r
        .count
        .map(|n| whole_number("count", &n))
        .transpose()
        .map_err(ServiceError::from)?;
    let query = SamplingDraft {
        candidate_slopes: r.candidate_slopes.map(SlopeRangeBody::triple),
        candidate_points: r.candidate_points.map(points),
        interest_slopes: r.interest_slopes.map(SlopeRangeBody::triple),
        interest_points: r.interest_points.map(points),
        roll_deg: r.roll_deg,
        roughness_m: r.roughness_m,
        max_p_unsafe: r.max_p_unsafe,
        y_threshold: r.y_threshold,
        count,
    }
    .parse()
    .map_err(ServiceError::from)?;
    Ok(Json(
        blocking(&s, move |s| s.suggest_samples(&id, index, &query)).await?,
    ))
}

// The schema attributes above take literals; this keeps them the domain's.
const _: () =
    assert!(MAX_SAMPLING_CANDIDATES == 200 && MAX_INTEREST_POINTS == 50 && MAX_SUGGESTIONS == 20);

//! `/v1/missions`: missions, their samples, models and queries.

use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::body::{ApiJson, RawBody, batch_key, ingest_reply, parse_batch};
use super::bounded::{Bounded, Capped};
use super::domains::WithData;
use super::error::ApiError;
use super::extract::{ApiPath, ApiQuery};
use super::openapi::{
    BodyRefusals, Conflicts, ExtrapolationRefusal, GridRefusals, IdempotencyKeyHeader,
    MissionBatch, QueryPointsSchema, Refusals,
};
use super::warning::extrapolation_warning;
use super::{CurveQuery, blocking};
use crate::api::parse;
use crate::domain::query::{MAX_POINT_COORDINATES, OnExtrapolation, PointDetail};
use crate::domain::{Batch, MissionId, Owner, SourceDomain};
use crate::samples::Index;
use crate::service::{
    Curve, Ingested, ModelView, Prediction, Promotion, RiskAnswer, SamplePage, Service,
    ServiceError,
};
use crate::service::{CurveInputs, MAX_QUERY_POINTS, PredictQuery};

type AppState = State<Arc<Service>>;

/// The missions' operations, documented by their `#[utoipa::path]`.
pub fn routes() -> OpenApiRouter<Arc<Service>> {
    super::mission_records::routes()
        .routes(routes!(post_samples, get_samples))
        .routes(routes!(model))
        .routes(routes!(predict))
        .routes(routes!(risk))
        .routes(routes!(super::route_queries::evaluate_route))
        .routes(routes!(super::route_queries::compare_routes))
        .routes(routes!(curve))
        .routes(routes!(promote))
        .routes(routes!(super::telemetry::post_telemetry))
        .routes(routes!(super::events::mission_events))
}

/// Append in-situ samples (all or nothing), as JSON or CSV; the models
/// retrain in the background.
#[utoipa::path(post, path = "/v1/missions/{id}/samples", tag = "missions",
    operation_id = "appendMissionSamples", security(("bearer" = ["ingest:{id}", "admin"])),
    params(("id" = MissionId, Path, description = "Mission id"),
        IdempotencyKeyHeader),
    request_body(content(
        (MissionBatch = "application/json"),
        (String = "text/csv", example = "domain,pitch_deg,slip,power_w,rover,time\nrough_sand,3.2,0.08,41.5,r1,2026-12-13T10:00:00Z\n"))),
    responses((status = 200, description = "Stored (or, for a retried key, stored before)", body = Ingested),
        Refusals, BodyRefusals, Conflicts))]
async fn post_samples(
    State(s): AppState,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
    RawBody(body): RawBody,
) -> Result<Response, ApiError> {
    let id = parse::mission_id(&id)?;
    let samples = parse_batch(&headers, &body)?;
    let batch = Batch::parse(Owner::Mission(id.as_str()), samples)
        .map_err(ServiceError::from)?
        .with_key(batch_key(&headers)?);
    Ok(ingest_reply(
        blocking(&s, move |s| s.ingest_mission_samples(&id, batch)).await?,
    ))
}

/// `?after=CURSOR&limit=N` of the sample listing.
#[derive(Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
struct PageQuery {
    /// Cursor from an earlier page's `next` (a whole number; a cursor
    /// past the last sample gives an empty page).
    #[param(nullable = false, minimum = 0)]
    after: Option<i64>,
    /// Most samples in the page (default 1000).
    #[param(nullable = false, minimum = 1, maximum = 10000)]
    limit: Option<usize>,
}

/// One page of samples as JSON, or with `Accept: text/csv` every sample
/// from the cursor on as CSV, read and sent page by page so neither side
/// holds the whole mission.
#[utoipa::path(get, path = "/v1/missions/{id}/samples", tag = "missions",
    operation_id = "listMissionSamples", security(("bearer" = ["read"])),
    params(("id" = MissionId, Path, description = "Mission id"), PageQuery),
    responses((status = 200, description = "A page of samples in arrival order; `next` is the cursor of the next page, absent on the last",
        content((SamplePage = "application/json"), (String = "text/csv"))), Refusals))]
async fn get_samples(
    State(s): AppState,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
    ApiQuery(q): ApiQuery<PageQuery>,
) -> Result<Response, ApiError> {
    let id = parse::mission_id(&id)?;
    let wants_csv = headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.contains("text/csv"));
    let after = q
        .after
        .map(|a| {
            u64::try_from(a).map_err(|_| {
                ApiError(ServiceError::Field(crate::domain::FieldError::new(
                    "after",
                    "must be a cursor of 0 or more",
                )))
            })
        })
        .transpose()?;
    if !wants_csv {
        let limit = q.limit;
        let page = blocking(&s, move |s| s.mission_samples_page(&id, after, limit)).await?;
        return Ok(Json(page).into_response());
    }
    let mut chunks = blocking(&s, {
        let service = Arc::clone(&s);
        move |_| service.mission_samples_csv(&id, after)
    })
    .await?;
    let (tx, rx) = tokio::sync::mpsc::channel::<Result<String, std::io::Error>>(2);
    // Only the page reads take a blocking thread: a slow client waits on
    // the channel, not on the pool.
    tokio::spawn(async move {
        loop {
            let read = tokio::task::spawn_blocking(move || (chunks.next(), chunks)).await;
            let Ok((Some(chunk), rest)) = read else {
                return;
            };
            chunks = rest;
            let chunk = chunk.map_err(|e| {
                tracing::warn!(error = %e, "CSV sample stream ended early");
                std::io::Error::other(e.to_string())
            });
            let failed = chunk.is_err();
            if tx.send(chunk).await.is_err() || failed {
                return; // the client left, or the text ended
            }
        }
    });
    let body = axum::body::Body::from_stream(tokio_stream::wrappers::ReceiverStream::new(rx));
    Ok(([(header::CONTENT_TYPE, "text/csv")], body).into_response())
}

/// A mission's model of one index: its state, history and (with
/// `with_data`) its export with the training data.
#[utoipa::path(get, path = "/v1/missions/{id}/models/{index}", tag = "missions",
    operation_id = "getMissionModel", security(("bearer" = ["read"])),
    params(("id" = MissionId, Path, description = "Mission id"),
        ("index" = Index, Path, description = "Index"), WithData),
    responses((status = 200, description = "The model", body = ModelView), Refusals))]
async fn model(
    State(s): AppState,
    ApiPath((id, index)): ApiPath<(String, String)>,
    ApiQuery(q): ApiQuery<WithData>,
) -> Result<Json<ModelView>, ApiError> {
    let (id, index) = (parse::mission_id(&id)?, parse::index(&index)?);
    Ok(Json(
        blocking(&s, move |s| s.mission_model(&id, index, q.with_data)).await?,
    ))
}

/// Query points, their number and length bounded while decoding.
type QueryPoints = Bounded<Capped<f64, MAX_POINT_COORDINATES>, MAX_QUERY_POINTS>;

impl QueryPoints {
    fn points(self) -> Vec<Vec<f64>> {
        self.0.into_iter().map(|p| p.0).collect()
    }
}

/// `POST /v1/missions/{id}/predict`.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct PredictRequest {
    /// The index to predict.
    #[schema(value_type = Index)]
    index: String,
    /// Query points.
    #[schema(value_type = QueryPointsSchema)]
    x: QueryPoints,
    /// Threshold of `p_risk` (default: the index's own, 0.6 for slip, none
    /// for power).
    #[serde(default)]
    y_threshold: Option<f64>,
    /// What to do with a point that no data surrounds: `answer` it,
    /// flagged (default), or `refuse` the query (422 naming the point).
    #[serde(default)]
    on_extrapolation: OnExtrapolation,
    /// List each point's mixture components too (default: only the
    /// answer's per-source summary).
    #[serde(default)]
    components: bool,
}

/// The predictive distribution (a mixture) at each query point.
#[utoipa::path(post, path = "/v1/missions/{id}/predict", tag = "missions",
    operation_id = "predict", security(("bearer" = ["read"])),
    params(("id" = MissionId, Path, description = "Mission id")), request_body = PredictRequest,
    responses((status = 200, description = "One prediction per point", body = Prediction),
        Refusals, BodyRefusals, Conflicts, ExtrapolationRefusal))]
async fn predict(
    State(s): AppState,
    ApiPath(id): ApiPath<String>,
    ApiJson(r): ApiJson<PredictRequest>,
) -> Result<(HeaderMap, Json<Prediction>), ApiError> {
    let (id, index) = (parse::mission_id(&id)?, parse::index(&r.index)?);
    let x = r.x.points();
    let detail = PointDetail::with_components(r.components);
    let query = PredictQuery {
        index,
        y_threshold: r.y_threshold,
        on_extrapolation: r.on_extrapolation,
        detail,
    };
    let answer = crate::api::predict(&s, id, x, query).await?;
    Ok((
        extrapolation_warning("points", &answer.extrapolated),
        Json(answer),
    ))
}

/// `POST /v1/missions/{id}/risk`.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct RiskRequest {
    /// The index whose risk is asked.
    #[schema(value_type = Index)]
    index: String,
    /// Query points.
    #[schema(value_type = QueryPointsSchema)]
    x: QueryPoints,
    /// The value that is a failure: risk is P(y >= y_threshold).
    y_threshold: f64,
    /// A point is `high` when its risk is at least this.
    #[schema(minimum = 0.0, maximum = 1.0)]
    p_threshold: f64,
    /// CVaR level in (0, 1), when CVaR is wanted.
    #[serde(default)]
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 1.0)]
    cvar_alpha: Option<f64>,
    /// What to do with a point that no data surrounds: `answer` it,
    /// flagged (default), or `refuse` the query (422 naming the point).
    #[serde(default)]
    on_extrapolation: OnExtrapolation,
}

/// The risk P(y >= y_threshold) at each point, labelled at p_threshold
/// (method.md §6), and CVaR when asked.
#[utoipa::path(post, path = "/v1/missions/{id}/risk", tag = "missions",
    operation_id = "risk", security(("bearer" = ["read"])),
    params(("id" = MissionId, Path, description = "Mission id")), request_body = RiskRequest,
    responses((status = 200, description = "One answer per point", body = RiskAnswer),
        Refusals, BodyRefusals, Conflicts, ExtrapolationRefusal))]
async fn risk(
    State(s): AppState,
    ApiPath(id): ApiPath<String>,
    ApiJson(r): ApiJson<RiskRequest>,
) -> Result<(HeaderMap, Json<RiskAnswer>), ApiError> {
    let (id, index) = (parse::mission_id(&id)?, parse::index(&r.index)?);
    let answer = blocking(&s, move |s| {
        s.risk(
            &id,
            index,
            &r.x.points(),
            r.y_threshold,
            r.p_threshold,
            r.cvar_alpha,
            r.on_extrapolation,
        )
    })
    .await?;
    Ok((
        extrapolation_warning("points", &answer.extrapolated),
        Json(answer),
    ))
}

/// The predictive curve along pitch, for dashboards.
#[utoipa::path(get, path = "/v1/missions/{id}/curve", tag = "missions",
    operation_id = "missionCurve", security(("bearer" = ["read"])),
    params(("id" = MissionId, Path, description = "Mission id"), CurveQuery),
    responses((status = 200, description = "The curve", body = Curve), Refusals, Conflicts, GridRefusals))]
async fn curve(
    State(s): AppState,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<CurveQuery>,
) -> Result<(HeaderMap, Json<Curve>), ApiError> {
    let (id, index) = (parse::mission_id(&id)?, parse::index(&q.index)?);
    let answer = blocking(&s, move |s| {
        let along = CurveInputs {
            roll_deg: q.roll_deg,
            roughness_m: q.roughness_m,
            detail: PointDetail::with_components(q.components.unwrap_or(false)),
        };
        s.curve(&id, index, q.from, q.to, q.step, q.y_threshold, &along)
    })
    .await?;
    Ok((
        extrapolation_warning("points", &answer.extrapolated),
        Json(answer),
    ))
}

/// Make the mission's samples a new source domain of the library.
#[utoipa::path(post, path = "/v1/missions/{id}/promote", tag = "missions",
    operation_id = "promoteMission", security(("bearer" = ["admin"])),
    params(("id" = MissionId, Path, description = "Mission id")), request_body = Promotion,
    responses((status = 201, description = "The new domain", body = SourceDomain),
        Refusals, BodyRefusals, Conflicts))]
async fn promote(
    State(s): AppState,
    ApiPath(id): ApiPath<String>,
    ApiJson(body): ApiJson<Promotion>,
) -> Result<(StatusCode, Json<SourceDomain>), ApiError> {
    let id = parse::mission_id(&id)?;
    Ok((
        StatusCode::CREATED,
        Json(blocking(&s, move |s| s.promote(&id, body)).await?),
    ))
}

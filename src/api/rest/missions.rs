//! `/v1/missions`: missions, their samples, models and queries.

use std::sync::Arc;

use axum::Json;
use axum::Router;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use axum::routing::{get, post};
use serde::Deserialize;
use serde_json::{Value, json};

use super::body::{ApiJson, RawBody, parse_batch};
use super::domains::WithData;
use super::error::ApiError;
use super::{CurveQuery, QueryRejection, blocking, curve_query};
use crate::service::{Curve, ModelView, NewMission, Prediction, Promotion, RiskAnswer, Service};
use crate::store::{DomainRecord, MissionRecord};

type AppState = State<Arc<Service>>;

pub fn routes() -> Router<Arc<Service>> {
    Router::new()
        .route("/v1/missions", post(create).get(list))
        .route("/v1/missions/{id}", get(one))
        .route(
            "/v1/missions/{id}/samples",
            post(post_samples).get(get_samples),
        )
        .route("/v1/missions/{id}/models/{index}", get(model))
        .route("/v1/missions/{id}/predict", post(predict))
        .route("/v1/missions/{id}/risk", post(risk))
        .route("/v1/missions/{id}/curve", get(curve))
        .route("/v1/missions/{id}/promote", post(promote))
        .route(
            "/v1/missions/{id}/events",
            get(super::events::mission_events),
        )
}

async fn create(
    State(s): AppState,
    ApiJson(body): ApiJson<NewMission>,
) -> Result<(StatusCode, Json<MissionRecord>), ApiError> {
    Ok((
        StatusCode::CREATED,
        Json(blocking(&s, move |s| s.create_mission(body)).await?),
    ))
}

async fn list(State(s): AppState) -> Result<Json<Vec<MissionRecord>>, ApiError> {
    Ok(Json(blocking(&s, |s| s.missions()).await?))
}

async fn one(State(s): AppState, Path(id): Path<String>) -> Result<Json<MissionRecord>, ApiError> {
    Ok(Json(blocking(&s, move |s| s.mission(&id)).await?))
}

async fn post_samples(
    State(s): AppState,
    Path(id): Path<String>,
    headers: HeaderMap,
    RawBody(body): RawBody,
) -> Result<Json<Value>, ApiError> {
    let samples = parse_batch(&headers, &body)?;
    let accepted = samples.len();
    let total = blocking(&s, move |s| s.ingest_mission_samples(&id, samples)).await?;
    Ok(Json(json!({ "accepted": accepted, "total": total })))
}

async fn get_samples(State(s): AppState, Path(id): Path<String>) -> Result<Json<Value>, ApiError> {
    let samples = blocking(&s, move |s| s.mission_samples(&id)).await?;
    Ok(Json(json!({ "samples": samples })))
}

async fn model(
    State(s): AppState,
    Path((id, index)): Path<(String, String)>,
    Query(q): Query<WithData>,
) -> Result<Json<ModelView>, ApiError> {
    Ok(Json(
        blocking(&s, move |s| s.mission_model(&id, &index, q.with_data)).await?,
    ))
}

fn default_y_threshold() -> f64 {
    0.6
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PredictRequest {
    index: String,
    x: Vec<Vec<f64>>,
    #[serde(default = "default_y_threshold")]
    y_threshold: f64,
}

async fn predict(
    State(s): AppState,
    Path(id): Path<String>,
    ApiJson(r): ApiJson<PredictRequest>,
) -> Result<Json<Prediction>, ApiError> {
    Ok(Json(
        blocking(&s, move |s| s.predict(&id, &r.index, &r.x, r.y_threshold)).await?,
    ))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RiskRequest {
    index: String,
    x: Vec<Vec<f64>>,
    y_threshold: f64,
    p_threshold: f64,
    #[serde(default)]
    cvar_alpha: Option<f64>,
}

async fn risk(
    State(s): AppState,
    Path(id): Path<String>,
    ApiJson(r): ApiJson<RiskRequest>,
) -> Result<Json<RiskAnswer>, ApiError> {
    Ok(Json(
        blocking(&s, move |s| {
            s.risk(
                &id,
                &r.index,
                &r.x,
                r.y_threshold,
                r.p_threshold,
                r.cvar_alpha,
            )
        })
        .await?,
    ))
}

async fn curve(
    State(s): AppState,
    Path(id): Path<String>,
    query: Result<Query<CurveQuery>, QueryRejection>,
) -> Result<Json<Curve>, ApiError> {
    let q = curve_query(query)?;
    Ok(Json(
        blocking(&s, move |s| {
            s.curve(
                &id,
                &q.index,
                q.from,
                q.to,
                q.step,
                q.y_threshold.unwrap_or_else(default_y_threshold),
            )
        })
        .await?,
    ))
}

async fn promote(
    State(s): AppState,
    Path(id): Path<String>,
    ApiJson(body): ApiJson<Promotion>,
) -> Result<(StatusCode, Json<DomainRecord>), ApiError> {
    Ok((
        StatusCode::CREATED,
        Json(blocking(&s, move |s| s.promote(&id, body)).await?),
    ))
}

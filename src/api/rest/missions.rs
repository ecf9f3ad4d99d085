//! `/v1/missions`: missions, their samples, models and queries.

use std::sync::Arc;

use axum::Json;
use axum::Router;
use axum::body::Bytes;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use axum::routing::{get, post};
use serde::Deserialize;
use serde_json::{Value, json};

use super::error::ApiError;
use super::{blocking, parse_batch};
use crate::service::{ModelView, NewMission, Prediction, RiskAnswer, Service};
use crate::store::MissionRecord;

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
}

async fn create(
    State(s): AppState,
    Json(body): Json<NewMission>,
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
    body: Bytes,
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

#[derive(Deserialize)]
struct ModelQuery {
    #[serde(default)]
    with_data: bool,
}

async fn model(
    State(s): AppState,
    Path((id, index)): Path<(String, String)>,
    Query(q): Query<ModelQuery>,
) -> Result<Json<ModelView>, ApiError> {
    Ok(Json(
        blocking(&s, move |s| s.mission_model(&id, &index, q.with_data)).await?,
    ))
}

fn default_y_threshold() -> f64 {
    0.6
}

#[derive(Deserialize)]
struct PredictRequest {
    index: String,
    x: Vec<Vec<f64>>,
    #[serde(default = "default_y_threshold")]
    y_threshold: f64,
}

async fn predict(
    State(s): AppState,
    Path(id): Path<String>,
    Json(r): Json<PredictRequest>,
) -> Result<Json<Prediction>, ApiError> {
    Ok(Json(
        blocking(&s, move |s| s.predict(&id, &r.index, &r.x, r.y_threshold)).await?,
    ))
}

#[derive(Deserialize)]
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
    Json(r): Json<RiskRequest>,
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

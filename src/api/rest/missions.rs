//! `/v1/missions`: missions, their samples, models and queries.

use std::collections::BTreeMap;
use std::sync::Arc;

use axum::Json;
use axum::Router;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::Deserialize;

use super::body::{ApiJson, RawBody, batch_key, ingest_reply, parse_batch};
use super::bounded::Bounded;
use super::domains::WithData;
use super::error::ApiError;
use super::{CurveQuery, QueryRejection, blocking, curve_query};
use crate::api::parse;
use crate::domain::query::MAX_POINT_COORDINATES;
use crate::domain::{Batch, IndexDraft, Mission, MissionDraft, MissionSpec, Owner, SourceDomain};
use crate::samples::csv::{CSV_HEADER, write_rows};
use crate::service::MAX_QUERY_POINTS;
use crate::service::{
    Curve, MAX_SAMPLE_PAGE, ModelView, Prediction, Promotion, RiskAnswer, Service, ServiceError,
};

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
            "/v1/missions/{id}/telemetry",
            post(super::telemetry::post_telemetry),
        )
        .route(
            "/v1/missions/{id}/events",
            get(super::events::mission_events),
        )
}

/// `POST /v1/missions` as JSON; unknown fields are refused.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MissionRequest {
    name: String,
    #[serde(default)]
    sources: Option<Vec<String>>,
    #[serde(default)]
    indices: Option<BTreeMap<String, IndexRequest>>,
    #[serde(default)]
    features: Option<Vec<String>>,
    #[serde(default)]
    seed: Option<u64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IndexRequest {
    #[serde(default)]
    lambda_threshold: Option<f64>,
    #[serde(default)]
    learning: Option<String>,
}

impl From<MissionRequest> for MissionDraft {
    fn from(r: MissionRequest) -> Self {
        Self {
            name: r.name,
            sources: r.sources,
            indices: r.indices.map(|m| {
                m.into_iter()
                    .map(|(index, s)| IndexDraft {
                        index,
                        lambda_threshold: s.lambda_threshold,
                        learning: s.learning,
                    })
                    .collect()
            }),
            features: r.features,
            seed: r.seed,
        }
    }
}

async fn create(
    State(s): AppState,
    ApiJson(body): ApiJson<MissionRequest>,
) -> Result<(StatusCode, Json<Mission>), ApiError> {
    let spec = MissionSpec::parse(body.into()).map_err(ServiceError::from)?;
    Ok((
        StatusCode::CREATED,
        Json(blocking(&s, move |s| s.create_mission(spec)).await?),
    ))
}

async fn list(State(s): AppState) -> Result<Json<Vec<Mission>>, ApiError> {
    Ok(Json(blocking(&s, |s| s.missions()).await?))
}

async fn one(State(s): AppState, Path(id): Path<String>) -> Result<Json<Mission>, ApiError> {
    let id = parse::mission_id(&id)?;
    Ok(Json(blocking(&s, move |s| s.mission(&id)).await?))
}

async fn post_samples(
    State(s): AppState,
    Path(id): Path<String>,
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
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PageQuery {
    after: Option<u64>,
    limit: Option<usize>,
}

/// One page of samples as JSON, or with `Accept: text/csv` every sample
/// from the cursor on as CSV, read and sent page by page so neither side
/// holds the whole mission.
async fn get_samples(
    State(s): AppState,
    Path(id): Path<String>,
    headers: HeaderMap,
    query: Result<Query<PageQuery>, QueryRejection>,
) -> Result<Response, ApiError> {
    let id = parse::mission_id(&id)?;
    let q = query.map(|q| q.0).map_err(|e| {
        ApiError(ServiceError::Invalid(format!(
            "samples take ?after=CURSOR&limit=N (whole numbers): {e}"
        )))
    })?;
    let wants_csv = headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.contains("text/csv"));
    let (after, limit) = (q.after, q.limit);
    let first = blocking(&s, {
        let id = id.clone();
        let limit = if wants_csv {
            Some(MAX_SAMPLE_PAGE)
        } else {
            limit
        };
        move |s| s.mission_samples_page(&id, after, limit)
    })
    .await?;
    if !wants_csv {
        return Ok(Json(first).into_response());
    }
    let (tx, rx) = tokio::sync::mpsc::channel::<Result<String, std::io::Error>>(2);
    tokio::spawn(async move {
        let mut text = String::from(CSV_HEADER);
        let mut page = first;
        loop {
            text.push_str(&write_rows(&page.samples));
            if tx.send(Ok(std::mem::take(&mut text))).await.is_err() {
                return; // the client left
            }
            let Some(next) = page.next else { return };
            let id = id.clone();
            page = match blocking(&s, move |s| {
                s.mission_samples_page(&id, Some(next), Some(MAX_SAMPLE_PAGE))
            })
            .await
            {
                Ok(p) => p,
                Err(e) => {
                    tracing::warn!(error = %e.0, "CSV sample stream ended early");
                    let _ = tx.send(Err(std::io::Error::other(e.0.to_string()))).await;
                    return;
                }
            };
        }
    });
    let body = axum::body::Body::from_stream(tokio_stream::wrappers::ReceiverStream::new(rx));
    Ok(([(header::CONTENT_TYPE, "text/csv")], body).into_response())
}

async fn model(
    State(s): AppState,
    Path((id, index)): Path<(String, String)>,
    Query(q): Query<WithData>,
) -> Result<Json<ModelView>, ApiError> {
    let (id, index) = (parse::mission_id(&id)?, parse::index(&index)?);
    Ok(Json(
        blocking(&s, move |s| s.mission_model(&id, index, q.with_data)).await?,
    ))
}

/// Query points, their number and length bounded while decoding.
type QueryPoints = Bounded<Bounded<f64, MAX_POINT_COORDINATES>, MAX_QUERY_POINTS>;

impl QueryPoints {
    fn points(self) -> Vec<Vec<f64>> {
        self.0.into_iter().map(|p| p.0).collect()
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PredictRequest {
    index: String,
    x: QueryPoints,
    #[serde(default)]
    y_threshold: Option<f64>,
}

async fn predict(
    State(s): AppState,
    Path(id): Path<String>,
    ApiJson(r): ApiJson<PredictRequest>,
) -> Result<Json<Prediction>, ApiError> {
    let (id, index) = (parse::mission_id(&id)?, parse::index(&r.index)?);
    Ok(Json(
        blocking(&s, move |s| {
            s.predict(&id, index, &r.x.points(), r.y_threshold)
        })
        .await?,
    ))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RiskRequest {
    index: String,
    x: QueryPoints,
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
    let (id, index) = (parse::mission_id(&id)?, parse::index(&r.index)?);
    Ok(Json(
        blocking(&s, move |s| {
            s.risk(
                &id,
                index,
                &r.x.points(),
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
    let (id, index) = (parse::mission_id(&id)?, parse::index(&q.index)?);
    Ok(Json(
        blocking(&s, move |s| {
            s.curve(&id, index, q.from, q.to, q.step, q.y_threshold)
        })
        .await?,
    ))
}

async fn promote(
    State(s): AppState,
    Path(id): Path<String>,
    ApiJson(body): ApiJson<Promotion>,
) -> Result<(StatusCode, Json<SourceDomain>), ApiError> {
    let id = parse::mission_id(&id)?;
    Ok((
        StatusCode::CREATED,
        Json(blocking(&s, move |s| s.promote(&id, body)).await?),
    ))
}

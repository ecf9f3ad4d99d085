//! `/v1/domains`: the source library.

use std::sync::Arc;

use axum::Json;
use axum::Router;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use axum::routing::{get, post};
use serde::Deserialize;
use serde_json::{Value, json};

use super::body::{ApiJson, RawBody, batch_key, ingest_reply, parse_batch};
use super::error::ApiError;
use super::{CurveQuery, QueryRejection, blocking, curve_query};
use crate::api::parse;
use crate::domain::{Batch, Owner, SourceDomain};
use crate::samples::Sample;
use crate::service::{DomainSummary, ReferenceCurve, ReferenceView, Service, ServiceError};

type AppState = State<Arc<Service>>;

pub fn routes() -> Router<Arc<Service>> {
    Router::new()
        .route("/v1/domains", get(list))
        .route(
            "/v1/domains/{name}",
            axum::routing::put(put_domain).delete(delete_domain),
        )
        .route(
            "/v1/domains/{name}/samples",
            post(post_samples).get(get_samples),
        )
        .route("/v1/domains/{name}/models/{index}", get(get_model))
        .route("/v1/domains/{name}/curve", get(curve))
}

async fn list(State(s): AppState) -> Result<Json<Vec<DomainSummary>>, ApiError> {
    Ok(Json(blocking(&s, |s| s.domains()).await?))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PutDomain {
    #[serde(default)]
    description: String,
    #[serde(default)]
    anchors: Vec<Sample>,
}

async fn put_domain(
    State(s): AppState,
    Path(name): Path<String>,
    ApiJson(body): ApiJson<PutDomain>,
) -> Result<Json<SourceDomain>, ApiError> {
    let name = parse::domain_name(&name)?;
    Ok(Json(
        blocking(&s, move |s| {
            s.put_domain(&name, body.description, body.anchors)
        })
        .await?,
    ))
}

async fn delete_domain(
    State(s): AppState,
    Path(name): Path<String>,
) -> Result<StatusCode, ApiError> {
    let name = parse::domain_name(&name)?;
    blocking(&s, move |s| s.delete_domain(&name)).await?;
    Ok(StatusCode::NO_CONTENT)
}

async fn post_samples(
    State(s): AppState,
    Path(name): Path<String>,
    headers: HeaderMap,
    RawBody(body): RawBody,
) -> Result<axum::response::Response, ApiError> {
    let name = parse::domain_name(&name)?;
    let samples = parse_batch(&headers, &body)?;
    let batch = Batch::parse(Owner::Domain(name.as_str()), samples)
        .map_err(ServiceError::from)?
        .with_key(batch_key(&headers)?);
    Ok(ingest_reply(
        blocking(&s, move |s| s.ingest_domain_samples(&name, batch)).await?,
    ))
}

async fn get_samples(
    State(s): AppState,
    Path(name): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let name = parse::domain_name(&name)?;
    let samples = blocking(&s, move |s| s.domain_samples(&name)).await?;
    Ok(Json(json!({ "samples": samples })))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct WithData {
    #[serde(default)]
    pub with_data: bool,
}

async fn get_model(
    State(s): AppState,
    Path((name, index)): Path<(String, String)>,
    Query(q): Query<WithData>,
) -> Result<Json<ReferenceView>, ApiError> {
    let (name, index) = (parse::domain_name(&name)?, parse::index(&index)?);
    Ok(Json(
        blocking(&s, move |s| s.reference_view(&name, index, q.with_data)).await?,
    ))
}

async fn curve(
    State(s): AppState,
    Path(name): Path<String>,
    query: Result<Query<CurveQuery>, QueryRejection>,
) -> Result<Json<ReferenceCurve>, ApiError> {
    let q = curve_query(query)?;
    if q.y_threshold.is_some() {
        return Err(ApiError(crate::service::ServiceError::Invalid(
            "a reference curve has no risk: y_threshold is for mission curves".into(),
        )));
    }
    let (name, index) = (parse::domain_name(&name)?, parse::index(&q.index)?);
    Ok(Json(
        blocking(&s, move |s| {
            s.reference_curve(&name, index, q.from, q.to, q.step)
        })
        .await?,
    ))
}

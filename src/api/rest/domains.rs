//! `/v1/domains`: the source library.

use std::sync::Arc;

use axum::Json;
use axum::Router;
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::routing::{get, post};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::error::ApiError;
use super::{blocking, parse_batch};
use crate::engine::data::Normalization;
use crate::engine::kernel::Kernel;
use crate::samples::{Index, Sample};
use crate::service::{DomainSummary, Service, ServiceError};
use crate::store::DomainRecord;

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
}

async fn list(State(s): AppState) -> Result<Json<Vec<DomainSummary>>, ApiError> {
    Ok(Json(blocking(&s, |s| s.domains()).await?))
}

#[derive(Deserialize)]
struct PutDomain {
    #[serde(default)]
    description: String,
    #[serde(default)]
    anchors: Vec<Sample>,
}

async fn put_domain(
    State(s): AppState,
    Path(name): Path<String>,
    Json(body): Json<PutDomain>,
) -> Result<Json<DomainRecord>, ApiError> {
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
    blocking(&s, move |s| s.delete_domain(&name)).await?;
    Ok(StatusCode::NO_CONTENT)
}

async fn post_samples(
    State(s): AppState,
    Path(name): Path<String>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Json<Value>, ApiError> {
    let samples = parse_batch(&headers, &body)?;
    let accepted = samples.len();
    let total = blocking(&s, move |s| s.ingest_domain_samples(&name, samples)).await?;
    Ok(Json(json!({ "accepted": accepted, "total": total })))
}

async fn get_samples(
    State(s): AppState,
    Path(name): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let samples = blocking(&s, move |s| s.domain_samples(&name)).await?;
    Ok(Json(json!({ "samples": samples })))
}

#[derive(Serialize)]
struct DomainModel {
    domain: String,
    index: Index,
    hyperparameters: Kernel,
    normalization: Normalization,
    noise_variance: f64,
    log_marginal_likelihood: f64,
    n_training: usize,
}

async fn get_model(
    State(s): AppState,
    Path((name, index)): Path<(String, String)>,
) -> Result<Json<DomainModel>, ApiError> {
    let view = blocking(&s, move |s| {
        let index = Index::parse(&index).map_err(ServiceError::Samples)?;
        let m = s.reference(&name, index)?;
        Ok(DomainModel {
            domain: name,
            index,
            hyperparameters: m.kernel().clone(),
            normalization: m.normalization(),
            noise_variance: m.noise_variance(),
            log_marginal_likelihood: m.log_marginal_likelihood(),
            n_training: m.data().len(),
        })
    })
    .await?;
    Ok(Json(view))
}

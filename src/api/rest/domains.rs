//! `/v1/domains`: the source library.

use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use serde::{Deserialize, Serialize};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::body::{ApiJson, RawBody, batch_key, ingest_reply, parse_batch};
use super::error::ApiError;
use super::extract::{ApiPath, ApiQuery};
use super::openapi::{
    Anchors, BodyRefusals, Conflicts, DomainBatch, GridRefusals, IdempotencyKeyHeader, Refusals,
};
use super::{ReferenceCurveQuery, blocking};
use crate::api::parse;
use crate::domain::{Batch, DomainName, Owner, SourceDomain};
use crate::samples::{Index, Sample};
use crate::service::{
    DomainSummary, Ingested, ReferenceCurve, ReferenceView, Service, ServiceError,
};

type AppState = State<Arc<Service>>;

/// The library's operations, documented by their `#[utoipa::path]`.
pub fn routes() -> OpenApiRouter<Arc<Service>> {
    OpenApiRouter::new()
        .routes(routes!(list))
        .routes(routes!(put_domain, delete_domain))
        .routes(routes!(post_samples, get_samples))
        .routes(routes!(get_model))
        .routes(routes!(curve))
}

/// List the source library.
#[utoipa::path(get, path = "/v1/domains", tag = "domains", operation_id = "listDomains",
    security(("bearer" = ["read"])),
    responses((status = 200, description = "Every domain", body = Vec<DomainSummary>), Refusals))]
async fn list(State(s): AppState) -> Result<Json<Vec<DomainSummary>>, ApiError> {
    Ok(Json(blocking(&s, |s| s.domains()).await?))
}

/// `PUT /v1/domains/{name}`: the domain's description and anchors.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct PutDomain {
    /// Free text.
    #[serde(default)]
    description: String,
    /// Artificial anchor samples (method.md §1), replacing any before.
    #[serde(default)]
    #[schema(value_type = Anchors)]
    anchors: Vec<Sample>,
}

/// Create a source domain or replace its description and anchors (its
/// samples are kept).
#[utoipa::path(put, path = "/v1/domains/{name}", tag = "domains", operation_id = "putDomain",
    security(("bearer" = ["admin"])),
    params(("name" = DomainName, Path, description = "Domain name")),
    request_body = PutDomain,
    responses((status = 200, description = "The domain as stored", body = SourceDomain),
        Refusals, BodyRefusals, Conflicts))]
async fn put_domain(
    State(s): AppState,
    ApiPath(name): ApiPath<String>,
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

/// Delete a source domain, its samples and reference fits; refused while a
/// mission uses it.
#[utoipa::path(delete, path = "/v1/domains/{name}", tag = "domains", operation_id = "deleteDomain",
    security(("bearer" = ["admin"])),
    params(("name" = DomainName, Path, description = "Domain name")),
    responses((status = 204, description = "Deleted"), Refusals, Conflicts))]
async fn delete_domain(
    State(s): AppState,
    ApiPath(name): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    let name = parse::domain_name(&name)?;
    blocking(&s, move |s| s.delete_domain(&name)).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Append measured samples to an existing domain (all or nothing), as
/// JSON or CSV; its reference GPRs refit in the background. A domain that
/// does not exist is 404: `PUT /v1/domains/{name}` creates one.
#[utoipa::path(post, path = "/v1/domains/{name}/samples", tag = "domains",
    operation_id = "appendDomainSamples", security(("bearer" = ["admin"])),
    params(("name" = DomainName, Path, description = "Domain name"),
        IdempotencyKeyHeader),
    request_body(content(
        (DomainBatch = "application/json"),
        (String = "text/csv", example = "pitch_deg,slip,power_w\n3.2,0.08,41.5\n"))),
    responses((status = 200, description = "Stored (or, for a retried key, stored before)", body = Ingested),
        Refusals, BodyRefusals, Conflicts))]
async fn post_samples(
    State(s): AppState,
    ApiPath(name): ApiPath<String>,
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

/// A domain's measured samples.
#[derive(Serialize, utoipa::ToSchema)]
struct DomainSamples {
    /// In arrival order.
    samples: Vec<Sample>,
}

/// Every measured sample of a domain.
#[utoipa::path(get, path = "/v1/domains/{name}/samples", tag = "domains",
    operation_id = "listDomainSamples", security(("bearer" = ["read"])),
    params(("name" = DomainName, Path, description = "Domain name")),
    responses((status = 200, description = "The samples", body = DomainSamples), Refusals))]
async fn get_samples(
    State(s): AppState,
    ApiPath(name): ApiPath<String>,
) -> Result<Json<DomainSamples>, ApiError> {
    let name = parse::domain_name(&name)?;
    let samples = blocking(&s, move |s| s.domain_samples(&name)).await?;
    Ok(Json(DomainSamples { samples }))
}

/// `?with_data=true` asks for the training set too.
#[derive(Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub(super) struct WithData {
    /// Include the training data in the export.
    #[serde(default)]
    #[param(value_type = Option<bool>, default = false)]
    pub with_data: bool,
}

/// A domain's reference GPR for one index.
#[utoipa::path(get, path = "/v1/domains/{name}/models/{index}", tag = "domains",
    operation_id = "getReferenceModel", security(("bearer" = ["read"])),
    params(("name" = DomainName, Path, description = "Domain name"),
        ("index" = Index, Path, description = "Index"), WithData),
    responses((status = 200, description = "The reference model and its state", body = ReferenceView),
        Refusals))]
async fn get_model(
    State(s): AppState,
    ApiPath((name, index)): ApiPath<(String, String)>,
    ApiQuery(q): ApiQuery<WithData>,
) -> Result<Json<ReferenceView>, ApiError> {
    let (name, index) = (parse::domain_name(&name)?, parse::index(&index)?);
    Ok(Json(
        blocking(&s, move |s| s.reference_view(&name, index, q.with_data)).await?,
    ))
}

/// A reference GPR's predictive curve along pitch (no risk: that is for
/// mission curves).
#[utoipa::path(get, path = "/v1/domains/{name}/curve", tag = "domains",
    operation_id = "referenceCurve", security(("bearer" = ["read"])),
    params(("name" = DomainName, Path, description = "Domain name"), ReferenceCurveQuery),
    responses((status = 200, description = "The curve", body = ReferenceCurve),
        Refusals, Conflicts, GridRefusals))]
async fn curve(
    State(s): AppState,
    ApiPath(name): ApiPath<String>,
    ApiQuery(q): ApiQuery<ReferenceCurveQuery>,
) -> Result<Json<ReferenceCurve>, ApiError> {
    let ReferenceCurveQuery(q) = q;
    if q.y_threshold.is_some() {
        return Err(ApiError(ServiceError::Invalid(
            "a reference curve has no risk: y_threshold is for mission curves".into(),
        )));
    }
    if q.roll_deg.is_some() || q.roughness_m.is_some() {
        return Err(ApiError(ServiceError::Invalid(
            "a reference curve is along pitch alone: roll_deg and roughness_m are for mission curves".into(),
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

//! `/v1/missions` and `/v1/missions/{id}`: the mission records themselves,
//! created, listed, read, changed and deleted.

use std::collections::BTreeMap;
use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::blocking;
use super::body::{ApiJson, whole_number};
use super::error::ApiError;
use super::extract::ApiPath;
use super::openapi::{BodyRefusals, Conflicts, Refusals, SourceList, SupportedFeatures};
use crate::api::parse;
use crate::domain::learning_method::LearningMethodName;
use crate::domain::{
    IndexDraft, LambdaThreshold, Mission, MissionDraft, MissionId, MissionName, MissionPatch,
    MissionPatchDraft, MissionSpec,
};
use crate::samples::Index;
use crate::service::{Service, ServiceError};

type AppState = State<Arc<Service>>;

/// The mission records' operations, documented by their `#[utoipa::path]`.
pub(super) fn routes() -> OpenApiRouter<Arc<Service>> {
    OpenApiRouter::new()
        .routes(routes!(create, list))
        .routes(routes!(one, change, delete))
}

/// `POST /v1/missions`; unknown fields are refused, what is left out (or
/// null) takes its default.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct MissionRequest {
    /// Human name.
    #[schema(value_type = MissionName)]
    name: String,
    /// Source domains, each once (default: every domain at creation).
    #[serde(default)]
    #[schema(value_type = Option<SourceList>)]
    sources: Option<Vec<String>>,
    /// Indices to model and their settings (default: slip and power, each
    /// with the default settings).
    #[serde(default)]
    #[schema(value_type = Option<IndexMap>)]
    indices: Option<BTreeMap<String, serde_json::Map<String, serde_json::Value>>>,
    /// Model inputs: `pitch_deg` first, then any of `roll_deg` and
    /// `roughness_m` in that order (default `[pitch_deg]`).
    #[serde(default)]
    #[schema(value_type = Option<SupportedFeatures>)]
    features: Option<Vec<String>>,
    /// Seed of every search (default 0).
    #[serde(default)]
    #[schema(value_type = Option<u64>, maximum = 9007199254740991_u64)]
    seed: Option<serde_json::Number>,
}

/// `indices` of a new mission: at least one index, each with its settings.
struct IndexMap;

impl utoipa::PartialSchema for IndexMap {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::ToSchema;
        let names = match Index::schema() {
            utoipa::openapi::RefOr::T(schema) => Some(schema),
            utoipa::openapi::RefOr::Ref(_) => None,
        };
        utoipa::openapi::ObjectBuilder::new()
            .property_names(names)
            .additional_properties(Some(utoipa::openapi::Ref::from_schema_name(
                IndexRequest::name(),
            )))
            .min_properties(Some(1))
            .into()
    }
}

impl utoipa::ToSchema for IndexMap {
    fn schemas(
        schemas: &mut Vec<(
            String,
            utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>,
        )>,
    ) {
        use utoipa::PartialSchema;
        schemas.push((IndexRequest::name().into(), IndexRequest::schema()));
        <IndexRequest as utoipa::ToSchema>::schemas(schemas);
    }
}

/// One index's settings; what is left out takes the default.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct IndexRequest {
    /// lam_th (default 0.8).
    #[serde(default)]
    #[schema(value_type = Option<LambdaThreshold>)]
    lambda_threshold: Option<f64>,
    /// The learning method (default `marginal_open`).
    #[serde(default)]
    #[schema(value_type = Option<LearningMethodName>)]
    learning: Option<String>,
}

impl MissionRequest {
    /// The draft: each index's settings decoded from an object (not the
    /// array form serde would also take), the seed a whole number (JSON
    /// Schema's integers include `7.0`).
    fn draft(self) -> Result<MissionDraft, ServiceError> {
        let indices = self.indices.map(index_drafts).transpose()?;
        let seed = self.seed.map(|n| whole_number("seed", &n)).transpose()?;
        Ok(MissionDraft {
            name: self.name,
            sources: self.sources,
            indices,
            features: self.features,
            seed,
        })
    }
}

/// Each index's settings decoded from an object (not the array form serde
/// would also take), naming the index whose settings do not decode.
fn index_drafts(
    map: BTreeMap<String, serde_json::Map<String, serde_json::Value>>,
) -> Result<Vec<IndexDraft>, ServiceError> {
    map.into_iter()
        .map(|(index, settings)| {
            let s: IndexRequest = serde_json::from_value(serde_json::Value::Object(settings))
                .map_err(|e| {
                    ServiceError::Field(crate::domain::FieldError::new(
                        format!("indices.{index}"),
                        e.to_string(),
                    ))
                })?;
            Ok(IndexDraft {
                index,
                lambda_threshold: s.lambda_threshold,
                learning: s.learning,
            })
        })
        .collect()
}

/// `PATCH /v1/missions/{id}`: what is left out stays as it is.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct MissionChange {
    /// New human name.
    #[serde(default, deserialize_with = "given")]
    #[schema(value_type = Option<MissionName>, nullable = false)]
    name: Option<String>,
    /// New source domains, each once; `null`: every domain of the library
    /// now, each index's model leaving out a domain without its samples.
    #[serde(default, deserialize_with = "given")]
    #[schema(value_type = Option<SourceList>)]
    sources: Option<Option<Vec<String>>>,
    /// New settings of indices the mission models; only the settings given
    /// change.
    #[serde(default, deserialize_with = "given")]
    #[schema(value_type = Option<IndexMap>, nullable = false)]
    indices: Option<BTreeMap<String, serde_json::Map<String, serde_json::Value>>>,
}

/// A field that is there (`Some`); a field left out is `None` by its
/// `#[serde(default)]`. `null` is there only where `T` takes it
/// (`Option<_>`: `Some(None)`), and refused elsewhere.
fn given<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    T::deserialize(d).map(Some)
}

impl MissionChange {
    fn draft(self) -> Result<MissionPatchDraft, ServiceError> {
        Ok(MissionPatchDraft {
            name: self.name,
            sources: self.sources,
            indices: self.indices.map(index_drafts).transpose()?,
        })
    }
}

/// Create a mission: a target surface with its chosen sources. Its models
/// train in the background once it has samples.
#[utoipa::path(post, path = "/v1/missions", tag = "missions", operation_id = "createMission",
    security(("bearer" = ["admin"])), request_body = MissionRequest,
    responses((status = 201, description = "Created", body = Mission), Refusals, BodyRefusals, Conflicts))]
async fn create(
    State(s): AppState,
    ApiJson(body): ApiJson<MissionRequest>,
) -> Result<(StatusCode, Json<Mission>), ApiError> {
    let spec = MissionSpec::parse(body.draft()?).map_err(ServiceError::from)?;
    Ok((
        StatusCode::CREATED,
        Json(blocking(&s, move |s| s.create_mission(spec)).await?),
    ))
}

/// Every mission.
#[utoipa::path(get, path = "/v1/missions", tag = "missions", operation_id = "listMissions",
    security(("bearer" = ["read"])),
    responses((status = 200, description = "The missions", body = Vec<Mission>), Refusals))]
async fn list(State(s): AppState) -> Result<Json<Vec<Mission>>, ApiError> {
    Ok(Json(blocking(&s, |s| s.missions()).await?))
}

/// One mission.
#[utoipa::path(get, path = "/v1/missions/{id}", tag = "missions", operation_id = "getMission",
    security(("bearer" = ["read"])),
    params(("id" = MissionId, Path, description = "Mission id")),
    responses((status = 200, description = "The mission", body = Mission), Refusals))]
async fn one(State(s): AppState, ApiPath(id): ApiPath<String>) -> Result<Json<Mission>, ApiError> {
    let id = parse::mission_id(&id)?;
    Ok(Json(blocking(&s, move |s| s.mission(&id)).await?))
}

/// Change a mission's name, sources or index settings. A change of sources
/// or settings retrains its models in the background (the current ones
/// keep answering); each new version records the method and lam_th it was
/// learned with.
#[utoipa::path(patch, path = "/v1/missions/{id}", tag = "missions", operation_id = "updateMission",
    security(("bearer" = ["admin"])), request_body = MissionChange,
    params(("id" = MissionId, Path, description = "Mission id")),
    responses((status = 200, description = "The mission as changed", body = Mission), Refusals, BodyRefusals, Conflicts))]
async fn change(
    State(s): AppState,
    ApiPath(id): ApiPath<String>,
    ApiJson(body): ApiJson<MissionChange>,
) -> Result<Json<Mission>, ApiError> {
    let id = parse::mission_id(&id)?;
    let patch = MissionPatch::parse(body.draft()?).map_err(ServiceError::from)?;
    Ok(Json(
        blocking(&s, move |s| s.update_mission(&id, patch)).await?,
    ))
}

/// Delete a mission with its samples, models and idempotency receipts, at
/// once; a retrain running for it publishes nothing. Its sources can then
/// be deleted, if no other mission uses them.
#[utoipa::path(delete, path = "/v1/missions/{id}", tag = "missions", operation_id = "deleteMission",
    security(("bearer" = ["admin"])),
    params(("id" = MissionId, Path, description = "Mission id")),
    responses((status = 204, description = "Deleted"), Refusals))]
async fn delete(State(s): AppState, ApiPath(id): ApiPath<String>) -> Result<StatusCode, ApiError> {
    let id = parse::mission_id(&id)?;
    blocking(&s, move |s| s.delete_mission(&id)).await?;
    Ok(StatusCode::NO_CONTENT)
}

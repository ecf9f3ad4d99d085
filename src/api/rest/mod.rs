//! The REST API (axum): routes, request bodies and the blocking bridge.

mod admission;
pub mod backup;
pub mod body;
mod bounded;
mod dashboard;
mod domains;
pub mod error;
mod events;
mod extract;
mod map_layers;
mod maps;
mod mission_records;
mod missions;
pub mod openapi;
mod route_queries;
mod sampling;
mod telemetry;
mod warning;

use std::sync::Arc;

use axum::Router;
use axum::routing::get;
use utoipa_axum::router::OpenApiRouter;

use crate::domain::query;
use crate::service::{Service, ServiceError};
use error::ApiError;

/// Largest request body accepted (bytes).
pub const MAX_BODY: usize = 16 * 1024 * 1024;

/// [`crate::api::blocking`] with the error mapped for REST.
async fn blocking<T: Send + 'static>(
    service: &Arc<Service>,
    f: impl FnOnce(&Service) -> Result<T, ServiceError> + Send + 'static,
) -> Result<T, ApiError> {
    super::blocking(service, f).await.map_err(ApiError)
}

/// `?index=slip&from=0&to=30&step=0.5[&y_threshold=0.6]` of the curve
/// endpoints; what is left out takes the default (`crate::domain::query`).
#[derive(serde::Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
struct CurveQuery {
    /// The index the curve is of.
    #[serde(default = "CurveQuery::default_index")]
    #[param(value_type = Option<crate::samples::Index>, default = "slip")]
    index: String,
    /// First pitch, degrees.
    #[serde(default = "CurveQuery::default_from")]
    #[param(value_type = Option<f64>, default = 0.0, minimum = -90.0, maximum = 90.0)]
    from: f64,
    /// Last pitch, degrees (at least `from`).
    #[serde(default = "CurveQuery::default_to")]
    #[param(value_type = Option<f64>, default = 30.0, minimum = -90.0, maximum = 90.0)]
    to: f64,
    /// Pitch step, degrees: more than 0, and (to - from) / step + 1 points
    /// at most the query limit.
    #[serde(default = "CurveQuery::default_step")]
    #[param(value_type = Option<f64>, default = 0.5, exclusive_minimum = 0.0)]
    step: f64,
    /// Risk threshold for `p_risk` (mission curves only; default: the
    /// index's own, 0.6 for slip, none for power).
    #[param(nullable = false)]
    y_threshold: Option<f64>,
    /// Roll held along the curve, degrees (mission curves of a mission
    /// that models roll; default 0).
    #[param(nullable = false)]
    roll_deg: Option<f64>,
    /// Roughness held along the curve, m (mission curves of a mission that
    /// models roughness; default 0).
    #[param(nullable = false)]
    roughness_m: Option<f64>,
    /// List each point's mixture components too (mission curves; default
    /// false: only the summary).
    #[param(nullable = false)]
    components: Option<bool>,
}

impl CurveQuery {
    fn default_index() -> String {
        query::DEFAULT_CURVE_INDEX.name().into()
    }
    fn default_from() -> f64 {
        query::DEFAULT_CURVE_FROM
    }
    fn default_to() -> f64 {
        query::DEFAULT_CURVE_TO
    }
    fn default_step() -> f64 {
        query::DEFAULT_CURVE_STEP
    }
}

/// The curve query of a reference GPR: the same without `y_threshold`,
/// `roll_deg` and `roughness_m` (a reference is along pitch alone).
#[derive(serde::Deserialize)]
#[serde(transparent)]
struct ReferenceCurveQuery(CurveQuery);

impl utoipa::IntoParams for ReferenceCurveQuery {
    fn into_params(
        parameter_in: impl Fn() -> Option<utoipa::openapi::path::ParameterIn>,
    ) -> Vec<utoipa::openapi::path::Parameter> {
        CurveQuery::into_params(parameter_in)
            .into_iter()
            .filter(|p| !["y_threshold", "roll_deg", "roughness_m"].contains(&p.name.as_str()))
            .collect()
    }
}

/// The operations router (its own port): liveness, readiness and
/// Prometheus metrics, never behind tokens, and the store's backup, which
/// is (see [`backup`]).
pub fn ops_router(service: Arc<Service>, access: backup::BackupAccess) -> Router {
    let backing_up = service.clone();
    Router::new()
        .route("/healthz", get(|| async { "ok" }))
        .route("/readyz", get(move || readiness(service.clone())))
        .route("/metrics", get(crate::api::observability::render))
        .route(
            "/backup",
            get(move |headers: axum::http::HeaderMap| {
                backup::backup(backing_up.clone(), access.clone(), headers)
            }),
        )
}

/// Ready (200, `"status": "ready"`) while the store answers; degraded
/// (200) while its disk is full (reads are served, writes refused) or
/// records are quarantined (everything else is served; an operator
/// repairs or deletes the record); unavailable (503) while the store
/// cannot be reached, so traffic goes to another replica. `store` and
/// `reason` say which and why in the database's own words. Answers at
/// once from the background probe's last finding, whatever the database
/// does.
async fn readiness(service: Arc<Service>) -> axum::response::Response {
    use axum::response::IntoResponse;
    let store = service.store_health().condition();
    let quarantined = service.quarantined();
    let (code, status) = if !store.serving() {
        (axum::http::StatusCode::SERVICE_UNAVAILABLE, "unavailable")
    } else if store.reason().is_some() || !quarantined.is_empty() {
        (axum::http::StatusCode::OK, "degraded")
    } else {
        (axum::http::StatusCode::OK, "ready")
    };
    let body = serde_json::json!({
        "status": status,
        "store": store.name(),
        "reason": store.reason(),
        "quarantined": quarantined,
    });
    (code, axum::Json(body)).into_response()
}

/// The API's operations with their documentation.
fn documented_routes() -> OpenApiRouter<Arc<Service>> {
    OpenApiRouter::new()
        .merge(domains::routes())
        .merge(missions::routes())
        .merge(maps::routes())
        .merge(map_layers::routes())
        .merge(sampling::routes())
}

/// The OpenAPI document `/openapi.json` serves.
pub fn openapi_document() -> utoipa::openapi::OpenApi {
    openapi::finish(documented_routes().into_openapi())
}

/// The REST router, every request admitted by `load` (bounded in
/// number and time) and every API request checked by `auth` (the dashboard's
/// page and assets are open: they hold no data). `shutdown` turning true
/// ends the open event streams, so a graceful stop does not wait on them.
pub fn router(
    service: Arc<Service>,
    auth: Arc<crate::api::auth::Auth>,
    shutdown: tokio::sync::watch::Receiver<bool>,
    load: Arc<crate::api::load::Load>,
) -> Router {
    let (routes, document) = documented_routes().split_for_parts();
    let api = routes
        .fallback(|| async {
            ApiError(ServiceError::NotFound(
                "no such path; see /openapi.json (or the page /api) for the API".into(),
            ))
        })
        .layer(axum::middleware::from_fn_with_state(
            auth.clone(),
            crate::api::guard::rest_guard,
        ));
    dashboard::routes()
        .merge(openapi::routes(openapi::finish(document)))
        .merge(api)
        .layer(axum::middleware::from_fn_with_state(auth, admission::admit))
        .layer(axum::Extension(events::Shutdown(shutdown)))
        .layer(axum::middleware::from_fn_with_state(
            load,
            crate::api::load::admit_rest,
        ))
        .layer(axum::middleware::from_fn(
            crate::api::observability::track_http,
        ))
        .layer(axum::middleware::from_fn(
            crate::api::request_id::trace_http,
        ))
        .layer(axum::extract::DefaultBodyLimit::max(MAX_BODY))
        .with_state(service)
}

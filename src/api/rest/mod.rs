//! The REST API (axum): routes, request bodies and the blocking bridge.

mod admission;
pub mod body;
mod bounded;
mod dashboard;
mod domains;
pub mod error;
mod events;
mod missions;
pub mod openapi;
mod telemetry;

use std::sync::Arc;

use axum::Router;
use axum::routing::get;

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
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct CurveQuery {
    #[serde(default = "CurveQuery::default_index")]
    index: String,
    #[serde(default = "CurveQuery::default_from")]
    from: f64,
    #[serde(default = "CurveQuery::default_to")]
    to: f64,
    #[serde(default = "CurveQuery::default_step")]
    step: f64,
    y_threshold: Option<f64>,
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

type QueryRejection = axum::extract::rejection::QueryRejection;

/// The curve query, or a problem saying what it takes.
fn curve_query(
    query: Result<axum::extract::Query<CurveQuery>, QueryRejection>,
) -> Result<CurveQuery, ApiError> {
    query.map(|q| q.0).map_err(|e| {
        ApiError(ServiceError::Invalid(format!(
            "curve takes ?index=slip&from=0&to=30&step=0.5 (numbers): {e}"
        )))
    })
}

/// The operations router (its own port, never behind tokens): liveness,
/// readiness and Prometheus metrics.
pub fn ops_router(service: Arc<Service>) -> Router {
    Router::new()
        .route("/healthz", get(|| async { "ok" }))
        .route("/readyz", get(move || readiness(service.clone())))
        .route("/metrics", get(crate::api::observability::render))
}

/// Ready whenever the service runs: `{"status": "ready", "quarantined":
/// [...]}`, listing each stored record that did not decode (the service
/// answers for everything else, so it stays in rotation; an operator
/// repairs or deletes the record).
async fn readiness(service: Arc<Service>) -> axum::Json<serde_json::Value> {
    let quarantined = service.quarantined();
    axum::Json(serde_json::json!({
        "status": if quarantined.is_empty() { "ready" } else { "degraded" },
        "quarantined": quarantined,
    }))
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
    let api = Router::new()
        .route("/openapi.json", get(openapi::document))
        .merge(domains::routes())
        .merge(missions::routes())
        .fallback(|| async {
            ApiError(ServiceError::NotFound(
                "no such path; see /openapi.json for the API".into(),
            ))
        })
        .layer(axum::middleware::from_fn_with_state(
            auth.clone(),
            crate::api::guard::rest_guard,
        ));
    dashboard::routes()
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

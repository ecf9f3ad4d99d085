//! `POST /v1/missions/{id}/telemetry`: raw rover records as JSON lines,
//! windowed by the same use case as gRPC `StreamTelemetry`.
//!
//! The first line is the header, the fields of the gRPC stream's first
//! message: `{"vehicle_toml": "...", "domain": "...", "window_s": 1.0}`
//! (`domain` and `window_s` optional). Every later line is one record of
//! the raw log format (`crate::processing::records`). The records are
//! windowed in groups, each group's samples stored before the next is read.

use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use serde::Deserialize;

use super::blocking;
use super::body::RawBody;
use super::error::ApiError;
use crate::api::parse;
use crate::domain::FieldError;
use crate::processing::Record;
use crate::service::{Service, ServiceError, TelemetryHeader, TelemetryReport};

/// Records windowed per call into the service: bounds the work between
/// two durable stores.
const RECORDS_PER_GROUP: usize = 4_096;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    vehicle_toml: String,
    #[serde(default)]
    domain: Option<String>,
    #[serde(default)]
    window_s: Option<f64>,
}

fn line_error(line: usize, e: impl std::fmt::Display) -> ApiError {
    ApiError(ServiceError::Field(FieldError::new(
        format!("line {line}"),
        e.to_string(),
    )))
}

/// Raw rover records as JSON lines: a header line, then one record per
/// line, windowed into samples and stored group by group.
#[utoipa::path(post, path = "/v1/missions/{id}/telemetry", tag = "missions",
    operation_id = "postTelemetry", security(("bearer" = ["ingest:{id}", "admin"])),
    params(("id" = crate::domain::MissionId, Path, description = "Mission id")),
    request_body(content((String = "application/x-ndjson"))),
    responses((status = 200, description = "What was windowed and stored", body = TelemetryReport),
        super::openapi::Refusals, super::openapi::BodyRefusals, super::openapi::Conflicts))]
pub(super) async fn post_telemetry(
    State(s): State<Arc<Service>>,
    super::extract::ApiPath(id): super::extract::ApiPath<String>,
    RawBody(body): RawBody,
) -> Result<Json<TelemetryReport>, ApiError> {
    let id = parse::mission_id(&id)?;
    let text = std::str::from_utf8(&body).map_err(|e| line_error(1, format!("not UTF-8: {e}")))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, first) = lines.next().ok_or_else(|| {
        line_error(
            1,
            "empty body: the first line is the header with vehicle_toml",
        )
    })?;
    let header: Header = serde_json::from_str(first).map_err(|e| line_error(1, e))?;
    let header = TelemetryHeader {
        vehicle_toml: header.vehicle_toml,
        domain: header.domain,
        window_s: header.window_s,
    };
    let records: Vec<Record> = lines
        .map(|(i, l)| serde_json::from_str(l).map_err(|e| line_error(i + 1, e)))
        .collect::<Result<_, _>>()?;
    let report = blocking(&s, move |s| {
        let mut session = s.open_telemetry(&id, header)?;
        let mut groups = records.into_iter().peekable();
        while groups.peek().is_some() {
            let group: Vec<Record> = groups.by_ref().take(RECORDS_PER_GROUP).collect();
            session.push(s, group)?;
        }
        session.finish(s)
    })
    .await?;
    Ok(Json(report))
}

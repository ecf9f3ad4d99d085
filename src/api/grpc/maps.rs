//! `Domains.ListMaps`, `PutMap`, `GetMap`, `DeleteMap` and
//! `Missions.Plan`: protobuf maps and plans into the domain's drafts
//! (parsed as REST parses its bodies) and the service's answers back.

use std::sync::Arc;

use tonic::{Response, Status};

use super::routes::reply as route_reply;
use crate::api::blocking;
use crate::api::grpc_proto::v1 as pb;
use crate::api::parse;
use crate::domain::FieldError;
use crate::domain::geotiff::parse_geotiff;
use crate::domain::plan::PlanDraft;
use crate::domain::route::SettingsDraft;
use crate::domain::terrain_map::{MapDraft, TerrainLayerDraft, parse_esri_ascii};
use crate::service::maps::MapSummary;
use crate::service::plan_views::PlanAnswer;
use crate::service::{Service, ServiceError};

fn summary(m: MapSummary, created: bool) -> pb::MapSummary {
    pb::MapSummary {
        name: m.name.to_string(),
        description: m.description,
        rows: m.rows as u64,
        cols: m.cols as u64,
        cell_size_m: m.cell_size_m,
        origin_x: m.origin_x,
        origin_y: m.origin_y,
        min_elevation_m: m.min_elevation_m,
        max_elevation_m: m.max_elevation_m,
        terrains: m
            .terrains
            .into_iter()
            .map(Option::unwrap_or_default)
            .collect(),
        created,
    }
}

/// Rows of `cols` cells from a flat row-major list.
fn rows(field: &str, flat: Vec<f64>, cols: u32) -> Result<Vec<Vec<f64>>, FieldError> {
    let cols = cols as usize;
    if cols == 0 || !flat.len().is_multiple_of(cols) {
        return Err(FieldError::new(
            field,
            format!("{} cells do not make rows of {cols}", flat.len()),
        ));
    }
    Ok(flat.chunks(cols).map(<[f64]>::to_vec).collect())
}

fn map_draft(r: pb::PutMapRequest) -> Result<MapDraft, FieldError> {
    let description = (!r.description.is_empty()).then_some(r.description);
    if !r.geotiff.is_empty() {
        return Ok(MapDraft {
            description,
            ..parse_geotiff(&r.geotiff)?
        });
    }
    if !r.ascii_grid.is_empty() {
        return Ok(MapDraft {
            description,
            ..parse_esri_ascii(&r.ascii_grid)?
        });
    }
    let cols = r.cols;
    Ok(MapDraft {
        description,
        origin_x: r.origin_x,
        origin_y: r.origin_y,
        cell_size_m: r.cell_size_m,
        elevation_m: rows("elevation_m", r.elevation_m, cols)?,
        terrain: r
            .terrain
            .into_iter()
            .enumerate()
            .map(|(i, l)| {
                Ok(TerrainLayerDraft {
                    domain: (!l.domain.is_empty()).then_some(l.domain),
                    probability: rows(&format!("terrain[{i}].probability"), l.probability, cols)?,
                })
            })
            .collect::<Result<_, FieldError>>()?,
    })
}

/// `ListMaps`.
pub(super) async fn list(service: &Arc<Service>) -> Result<Response<pb::ListMapsReply>, Status> {
    let maps = blocking(service, |s| s.map_summaries()).await?;
    Ok(Response::new(pb::ListMapsReply {
        maps: maps.into_iter().map(|m| summary(m, false)).collect(),
    }))
}

/// `PutMap`.
pub(super) async fn put(
    service: &Arc<Service>,
    r: pb::PutMapRequest,
) -> Result<Response<pb::MapSummary>, Status> {
    let name = parse::map_name(&r.name)?;
    let map = map_draft(r)
        .and_then(|d| d.parse(name))
        .map_err(ServiceError::from)?;
    let (m, created) = blocking(service, move |s| s.put_map(map)).await?;
    Ok(Response::new(summary(m, created)))
}

/// `GetMap`.
pub(super) async fn get(
    service: &Arc<Service>,
    r: pb::MapRef,
) -> Result<Response<pb::MapSummary>, Status> {
    let name = parse::map_name(&r.name)?;
    let m = blocking(service, move |s| s.map_summary(&name)).await?;
    Ok(Response::new(summary(m, false)))
}

/// `DeleteMap`.
pub(super) async fn delete(
    service: &Arc<Service>,
    r: pb::MapRef,
) -> Result<Response<pb::DeleteMapReply>, Status> {
    let name = parse::map_name(&r.name)?;
    blocking(service, move |s| s.delete_map(&name)).await?;
    Ok(Response::new(pb::DeleteMapReply {}))
}

fn plan_reply(a: &PlanAnswer) -> pb::PlanReply {
    pb::PlanReply {
        map: a.map.to_string(),
        max_p_unsafe: a.max_p_unsafe,
        objective: a.objective.into(),
        baseline: a.baseline.map(Into::into),
        within_budget: a.within_budget,
        mu: a.mu,
        path_xy: a.path.coordinates.iter().flatten().copied().collect(),
        segments: a
            .segments
            .iter()
            .map(|s| pb::RouteSegment {
                length_m: s.length_m,
                pitch_deg: s.pitch_deg,
                terrain: s.terrain.iter().map(super::routes::terrain).collect(),
                ..Default::default()
            })
            .collect(),
        evaluation: Some(route_reply(&a.evaluation)),
        front: a
            .front
            .iter()
            .map(|f| pb::FrontPoint {
                mu: f.mu,
                p_unsafe: f.p_unsafe,
                cost: f.cost,
                within_budget: f.within_budget,
                cells: f.cells as u64,
                surrogate_time_s: f.surrogate_time_s,
                independent_p_unsafe: f.independent_p_unsafe,
            })
            .collect(),
    }
}

/// `Plan`.
pub(super) async fn plan(
    service: &Arc<Service>,
    r: pb::PlanRequest,
) -> Result<Response<pb::PlanReply>, Status> {
    let id = parse::mission_id(&r.mission_id)?;
    let query = PlanDraft {
        map: r.map,
        start: (r.start_x, r.start_y),
        goal: (r.goal_x, r.goal_y),
        max_p_unsafe: r.max_p_unsafe,
        objective: r.objective,
        baseline: r.baseline,
        settings: SettingsDraft {
            speed_m_s: r.speed_m_s,
            y_threshold: r.y_threshold,
            energy_budget_j: None,
            cvar_alpha: r.cvar_alpha,
            samples: r.samples,
            seed: r.seed,
            noise: r.noise,
            on_extrapolation: r.on_extrapolation,
        },
    }
    .parse()
    .map_err(ServiceError::from)?;
    let answer = blocking(service, move |s| s.plan(&id, &query)).await?;
    Ok(Response::new(plan_reply(&answer)))
}

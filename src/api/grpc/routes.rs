//! `Missions.EvaluateRoute` and `Missions.CompareRoutes`: protobuf routes
//! into the domain's drafts (parsed as REST parses its body) and the
//! service's answers back.

use std::sync::Arc;

use tonic::{Response, Status};

use super::convert::{positions_to, support_to};
use crate::api::blocking;
use crate::api::grpc_proto::v1 as pb;
use crate::api::parse;
use crate::domain::route::{
    RouteDraft, SegmentDraft, SettingsDraft, TerrainDraft, parse_comparison,
};
use crate::service::route_views::{
    EstimateView, IndexSpreadView, RankedRoute, SegmentAnswer, SpreadView, TerrainModels,
    TerrainShareView,
};
use crate::service::{RouteAnswer, RouteComparison, Service, ServiceError};

/// An empty protobuf string is an unset field.
fn set(s: String) -> Option<String> {
    (!s.is_empty()).then_some(s)
}

fn draft(spec: pb::RouteSpec) -> RouteDraft {
    RouteDraft {
        segments: spec
            .segments
            .into_iter()
            .map(|s| SegmentDraft {
                length_m: s.length_m,
                pitch_deg: s.pitch_deg,
                roll_deg: s.roll_deg,
                roughness_m: s.roughness_m,
                terrain: s
                    .terrain
                    .into_iter()
                    .map(|t| TerrainDraft {
                        domain: set(t.domain),
                        mission: set(t.mission),
                        probability: t.probability,
                    })
                    .collect(),
            })
            .collect(),
        settings: SettingsDraft {
            speed_m_s: spec.speed_m_s,
            y_threshold: spec.y_threshold,
            energy_budget_j: spec.energy_budget_j,
            cvar_alpha: spec.cvar_alpha,
            samples: spec.samples,
            seed: spec.seed,
            noise: spec.noise,
            on_extrapolation: spec.on_extrapolation,
        },
    }
}

fn spread(s: SpreadView) -> pb::Spread {
    pb::Spread {
        median: s.median,
        lower: s.lower,
        upper: s.upper,
    }
}

fn index_spread(s: IndexSpreadView) -> pb::IndexSpread {
    pb::IndexSpread {
        mean: s.mean,
        lower: s.lower,
        upper: s.upper,
    }
}

fn estimate(e: EstimateView) -> pb::Estimate {
    pb::Estimate {
        p: e.p,
        standard_error: e.standard_error,
    }
}

pub(super) fn terrain(t: &TerrainShareView) -> pb::TerrainShare {
    pb::TerrainShare {
        domain: t.domain.as_ref().map(|d| d.to_string()).unwrap_or_default(),
        mission: t
            .mission
            .as_ref()
            .map(|m| m.to_string())
            .unwrap_or_default(),
        probability: Some(t.probability),
    }
}

pub(super) fn models(m: &TerrainModels) -> pb::TerrainModels {
    let t = terrain(&m.terrain);
    pb::TerrainModels {
        mission: t.mission,
        domain: t.domain,
        slip_version: m.slip_version,
        power_version: m.power_version,
    }
}

fn segment(s: &SegmentAnswer) -> pb::SegmentAnswer {
    pb::SegmentAnswer {
        length_m: s.length_m,
        pitch_deg: s.pitch_deg,
        descent: s.descent,
        terrain: s.terrain.iter().map(terrain).collect(),
        slip: s.slip.map(index_spread),
        p_risk: s.p_risk,
        p_stuck: s.p_stuck,
        power: s.power.map(index_spread),
        time_s: Some(spread(s.time_s)),
        energy_j: s.energy_j.map(spread),
        time_at_mean_slip_s: s.time_at_mean_slip_s,
        support: s.support.as_ref().map(support_to),
    }
}

/// A route answer as protobuf.
pub(super) fn reply(a: &RouteAnswer) -> pb::RouteReply {
    pb::RouteReply {
        mission: a.mission.to_string(),
        terrains: a.terrains.iter().map(models).collect(),
        y_threshold: a.y_threshold,
        speed_m_s: a.speed_m_s,
        noise: a.noise.into(),
        samples: a.samples as u64,
        seed: a.seed,
        p_safe: Some(estimate(a.p_safe)),
        p_risk: a.p_risk,
        p_stuck: Some(estimate(a.p_stuck)),
        time_s: Some(spread(a.time_s)),
        cvar_alpha: a.cvar_alpha,
        time_cvar_s: a.time_cvar_s,
        energy_j: a.energy_j.map(spread),
        energy_budget_j: a.energy_budget_j,
        p_over_budget: a.p_over_budget.map(estimate),
        riskiest_segment: a.riskiest_segment.map(|i| i as u64),
        segments: a.segments.iter().map(segment).collect(),
        extrapolated_segments: positions_to(&a.extrapolated_segments),
    }
}

fn ranked(r: &RankedRoute) -> pb::RankedRoute {
    pb::RankedRoute {
        name: r.name.clone(),
        route: r.route as u64,
        p_risk: r.p_risk,
        energy_median_j: r.energy_median_j,
        time_median_s: r.time_median_s,
    }
}

/// `EvaluateRoute`.
pub(super) async fn evaluate(
    service: &Arc<Service>,
    r: pb::RouteRequest,
) -> Result<Response<pb::RouteReply>, Status> {
    let id = parse::mission_id(&r.mission_id)?;
    let spec = r
        .route
        .ok_or_else(|| ServiceError::Invalid("route: required".into()))?;
    let query = draft(spec).parse().map_err(ServiceError::from)?;
    let answer = blocking(service, move |s| s.evaluate_route(&id, &query)).await?;
    Ok(Response::new(reply(&answer)))
}

/// `CompareRoutes`.
pub(super) async fn compare(
    service: &Arc<Service>,
    r: pb::CompareRoutesRequest,
) -> Result<Response<pb::CompareRoutesReply>, Status> {
    let id = parse::mission_id(&r.mission_id)?;
    let routes = r
        .routes
        .into_iter()
        .enumerate()
        .map(|(i, n)| {
            let spec = n
                .route
                .ok_or_else(|| ServiceError::Invalid(format!("routes[{i}].route: required")))?;
            Ok((n.name, draft(spec)))
        })
        .collect::<Result<Vec<_>, ServiceError>>()?;
    let routes = parse_comparison(routes).map_err(ServiceError::from)?;
    let c: RouteComparison = blocking(service, move |s| s.compare_routes(&id, &routes)).await?;
    Ok(Response::new(pb::CompareRoutesReply {
        ranking: c.ranking.iter().map(ranked).collect(),
        routes: c.routes.iter().map(reply).collect(),
    }))
}

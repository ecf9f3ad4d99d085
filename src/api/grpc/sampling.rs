//! `SuggestSamples`: where the mission should sample next (method.md
//! §14), parsed as REST parses its body.

use std::sync::Arc;

use tonic::{Response, Status};

use super::convert::support_to;
use crate::api::blocking;
use crate::api::grpc_proto::v1 as pb;
use crate::api::parse;
use crate::domain::sampling::SamplingDraft;
use crate::service::sampling_views::SamplingAdvice;
use crate::service::{Service, ServiceError};

/// `SuggestSamples`.
pub(super) async fn suggest_samples(
    service: &Arc<Service>,
    r: pb::SuggestSamplesRequest,
) -> Result<Response<pb::SuggestSamplesReply>, Status> {
    let (id, index) = (parse::mission_id(&r.mission_id)?, parse::index(&r.index)?);
    let range = |s: Option<pb::SlopeRange>| s.map(|s| (s.from, s.to, s.step));
    // An empty repeated field is a field left out.
    let points = |p: Vec<pb::Point>| (!p.is_empty()).then(|| super::missions::points(p));
    let query = SamplingDraft {
        candidate_slopes: range(r.candidate_slopes),
        candidate_points: points(r.candidate_points),
        interest_slopes: range(r.interest_slopes),
        interest_points: points(r.interest_points),
        roll_deg: r.roll_deg,
        roughness_m: r.roughness_m,
        max_p_unsafe: r.max_p_unsafe,
        y_threshold: r.y_threshold,
        count: r.count,
    }
    .parse()
    .map_err(ServiceError::from)?;
    let advice = blocking(service, move |s| s.suggest_samples(&id, index, &query)).await?;
    Ok(Response::new(reply(&advice)))
}

fn reply(a: &SamplingAdvice) -> pb::SuggestSamplesReply {
    pb::SuggestSamplesReply {
        model_version: a.model_version,
        y_threshold: a.y_threshold,
        candidates: a.candidates as u64,
        safe_candidates: a.safe_candidates as u64,
        interest_points: a.interest_points as u64,
        suggestions: a
            .suggestions
            .iter()
            .map(|s| pb::SampleSuggestion {
                x: s.x.clone(),
                score: s.score,
                information: s.information,
                variance_reduction: s.variance_reduction,
                p_risk: s.p_risk,
                support: Some(support_to(&s.support)),
            })
            .collect(),
    }
}

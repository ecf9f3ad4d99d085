//! Where a mission should sample next (method.md §14): candidates scored
//! from the current model's joint predictive, never waiting for training.

use travd_engine::advice::suggest::advise;
use travd_engine::base::data::points;

use crate::domain::query::{PointDetail, default_y_threshold};
use crate::domain::sampling::{Inputs, SamplingQuery};
use crate::domain::{FieldError, Mission, MissionId};
use crate::samples::Index;

use super::Service;
use super::error::ServiceError;
use super::queries::CurveInputs;
use super::sampling_views::{SampleSuggestion, SamplingAdvice};

impl Service {
    /// Up to `q.count` inputs where a sample of `index` would teach the
    /// mission's model the most, among the candidates it thinks safe.
    #[tracing::instrument(skip_all, fields(mission = id.as_str(), index = index.name()))]
    pub fn suggest_samples(
        &self,
        id: &MissionId,
        index: Index,
        q: &SamplingQuery,
    ) -> Result<SamplingAdvice, ServiceError> {
        let mission = self.mission(id)?;
        let candidates = inputs(&mission, q, &q.candidates, "candidate_points")?;
        let interest = inputs(&mission, q, &q.interest, "interest_points")?;
        let y_threshold = q
            .y_threshold
            .or_else(|| default_y_threshold(index))
            .ok_or_else(|| {
                FieldError::new(
                    "y_threshold",
                    format!("{} has no default threshold: give one", index.name()),
                )
            })?;
        let n = candidates.len();
        let rows = [candidates, interest].concat();
        let index = self.model_index(&mission, index)?;
        let (state, model) = self.ready_model(&mission, index)?;
        let advice = advise(
            &model,
            points(&rows)?.as_ref(),
            n,
            y_threshold,
            q.max_p_unsafe,
            q.count,
        )?;
        Ok(SamplingAdvice {
            model_version: state.version,
            y_threshold,
            candidates: n,
            safe_candidates: advice
                .p_risk
                .iter()
                .filter(|p| **p <= q.max_p_unsafe)
                .count(),
            interest_points: rows.len() - n,
            suggestions: advice
                .picks
                .iter()
                .map(|p| SampleSuggestion {
                    x: rows[p.candidate].clone(),
                    score: p.score,
                    information: p.information,
                    variance_reduction: p.variance_reduction,
                    p_risk: advice.p_risk[p.candidate],
                    support: advice.support[p.candidate].into(),
                })
                .collect(),
        })
    }
}

/// The points of `set`: a slope range extended by the held roll and
/// roughness, or points checked against the mission's features.
fn inputs(
    mission: &Mission,
    q: &SamplingQuery,
    set: &Inputs,
    field: &str,
) -> Result<Vec<Vec<f64>>, ServiceError> {
    match set {
        Inputs::Slopes(range) => CurveInputs {
            roll_deg: q.roll_deg,
            roughness_m: q.roughness_m,
            detail: PointDetail::with_components(false),
        }
        .points(
            range.pitches().into_iter().map(|p| vec![p]).collect(),
            &mission.features,
        ),
        Inputs::Points(points) => {
            let width = mission.features.len();
            if let Some(i) = points.iter().position(|p| p.len() != width) {
                return Err(FieldError::new(
                    format!("{field}[{i}]"),
                    format!(
                        "has {} values; the mission's points have {width} ({})",
                        points[i].len(),
                        mission
                            .features
                            .iter()
                            .map(|f| f.name())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
                .into());
            }
            Ok(points.clone())
        }
    }
}

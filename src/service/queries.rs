//! Queries: predictive distributions, risk and curves from the current
//! model version, never waiting for training.

use std::sync::Arc;

use crate::domain::query::{OnExtrapolation, PointDetail, default_y_threshold};
use crate::domain::{DomainName, FieldError, Mission, MissionId};
use crate::samples::{Feature, Index, PITCH_RANGE};
use travd_engine::base::data::points;
use travd_engine::base::support::{PointSupport, extrapolated_positions};
use travd_engine::mixture::mstgpr::{MixturePrediction, MsTgpr};
use travd_engine::mixture::risk::{check_probability, cvar, label, p_risk};
use travd_engine::mixture::summary::{summarize_points, summarize_sources};

use super::Service;
use super::error::ServiceError;
use super::models::ModelState;
use super::prediction_views::PointSummary;
use super::views::{Curve, PointRisk, Prediction, ReferenceCurve, ReferencePoint, RiskAnswer};

/// Most points one query may ask for.
pub const MAX_QUERY_POINTS: usize = 10_000;

/// What a predict asks of its points.
#[derive(Debug, Clone, Copy)]
pub struct PredictQuery {
    /// The index predicted.
    pub index: Index,
    /// The threshold of `p_risk`; the index's default when `None`.
    pub y_threshold: Option<f64>,
    /// What to do with a point no data surrounds.
    pub on_extrapolation: OnExtrapolation,
    /// Whether each point lists its components.
    pub detail: PointDetail,
}

impl Service {
    /// The current model's predictive mixture at `x`, with the model that
    /// gave it. Checks in the order a client fixes its request: what it
    /// names, then what it asks, then readiness.
    fn predict_mixture(
        &self,
        mission: &Mission,
        index: Index,
        x: &[Vec<f64>],
        y_threshold: Option<f64>,
        on_extrapolation: OnExtrapolation,
    ) -> Result<(Arc<ModelState>, faer::Mat<f64>, MixturePrediction), ServiceError> {
        if y_threshold.is_some_and(|t| !t.is_finite()) {
            return Err(FieldError::new("y_threshold", "must be finite").into());
        }
        let index = self.model_index(mission, index)?;
        let q = query(x, &mission.features)?;
        let (state, model) = self.ready_model(mission, index)?;
        let prediction = model.predict(q.as_ref())?;
        if on_extrapolation == OnExtrapolation::Refuse
            && let Some(i) = extrapolated(&prediction.support).first()
        {
            return Err(ServiceError::Extrapolated(FieldError::new(
                format!("x[{i}]"),
                format!(
                    "query point {i} {:?} lies outside the target's samples and every source's data",
                    x[*i]
                ),
            )));
        }
        Ok((state, q, prediction))
    }

    /// The current version of a mission's model of `index` (which it
    /// models), and the model; [`ServiceError::NotReady`] before the first.
    pub(super) fn ready_model(
        &self,
        mission: &Mission,
        index: Index,
    ) -> Result<(Arc<ModelState>, Arc<MsTgpr>), ServiceError> {
        let id = &mission.id;
        let state = self.models.get(id.as_str(), index);
        let Some(model) = state.model.clone() else {
            let why = state
                .error
                .clone()
                .unwrap_or_else(|| "no model has been trained yet".into());
            return Err(ServiceError::NotReady(format!(
                "{} model of mission {id}: {why}",
                index.name()
            )));
        };
        Ok((state, model))
    }

    /// Predictive distributions at `x` (one row of the mission's features
    /// per point).
    #[tracing::instrument(skip_all, fields(mission = id.as_str(), index = query.index.name(), points = x.len()))]
    pub fn predict(
        &self,
        id: &MissionId,
        x: &[Vec<f64>],
        query: PredictQuery,
    ) -> Result<Prediction, ServiceError> {
        self.predict_on(&self.mission(id)?, x, query)
    }

    /// As [`Service::predict`] when the mission is held in memory, which
    /// never waits on the store: a small query may then run where it
    /// arrives. `None` when the mission is not held.
    pub fn predict_held(
        &self,
        id: &MissionId,
        x: &[Vec<f64>],
        query: PredictQuery,
    ) -> Option<Result<Prediction, ServiceError>> {
        let mission = self.held_mission(id)?;
        Some(self.predict_on(&mission, x, query))
    }

    fn predict_on(
        &self,
        mission: &Mission,
        x: &[Vec<f64>],
        query: PredictQuery,
    ) -> Result<Prediction, ServiceError> {
        let y_threshold = query
            .y_threshold
            .or_else(|| default_y_threshold(query.index));
        let (state, q, p) =
            self.predict_mixture(mission, query.index, x, y_threshold, query.on_extrapolation)?;
        Ok(Prediction {
            model_version: state.version,
            points: summarize_points(
                &p,
                q.as_ref(),
                y_threshold,
                query.detail == PointDetail::Components,
            )
            .into_iter()
            .map(|point| PointSummary::of(point, query.detail))
            .collect(),
            sources: summarize_sources(&p).into_iter().map(Into::into).collect(),
            extrapolated: extrapolated(&p.support),
        })
    }

    /// Risk at `x` (method.md §6).
    #[tracing::instrument(skip_all, fields(mission = id.as_str(), index = index.name(), points = x.len()))]
    #[allow(clippy::too_many_arguments)]
    pub fn risk(
        &self,
        id: &MissionId,
        index: Index,
        x: &[Vec<f64>],
        y_threshold: f64,
        p_threshold: f64,
        cvar_alpha: Option<f64>,
        on_extrapolation: OnExtrapolation,
    ) -> Result<RiskAnswer, ServiceError> {
        check_probability("p_threshold", p_threshold)?;
        let mission = self.mission(id)?;
        let (state, _, p) =
            self.predict_mixture(&mission, index, x, Some(y_threshold), on_extrapolation)?;
        let points = (0..p.len())
            .map(|i| {
                let obs = p.observation(i);
                let risk = p_risk(&obs, y_threshold);
                Ok(PointRisk {
                    x: x[i].clone(),
                    p_risk: risk,
                    label: label(risk, p_threshold).into(),
                    cvar: cvar_alpha.map(|a| cvar(&obs, a)).transpose()?,
                    support: p.support[i].into(),
                })
            })
            .collect::<Result<_, ServiceError>>()?;
        Ok(RiskAnswer {
            model_version: state.version,
            points,
            extrapolated: extrapolated(&p.support),
        })
    }

    /// The predictive curve on `from..=to` every `step` degrees of pitch,
    /// at the given roll and roughness for a mission that models them (0,
    /// a straight climb on a smooth bed, when left out).
    #[allow(clippy::too_many_arguments)]
    #[tracing::instrument(skip_all, fields(mission = id.as_str(), index = index.name()))]
    pub fn curve(
        &self,
        id: &MissionId,
        index: Index,
        from: f64,
        to: f64,
        step: f64,
        y_threshold: Option<f64>,
        along: &CurveInputs,
    ) -> Result<Curve, ServiceError> {
        let mission = self.mission(id)?;
        let x = along.points(pitch_grid(from, to, step)?, &mission.features)?;
        let y_threshold = y_threshold.or_else(|| default_y_threshold(index));
        let prediction = self.predict_on(
            &mission,
            &x,
            PredictQuery {
                index,
                y_threshold,
                on_extrapolation: OnExtrapolation::Answer,
                detail: along.detail,
            },
        )?;
        Ok(Curve {
            index,
            model_version: prediction.model_version,
            y_threshold,
            points: prediction.points,
            extrapolated: prediction.extrapolated,
        })
    }

    /// A source domain's reference GPR along pitch: the last fit shown
    /// (possibly of older data while a refit runs), never waiting for one.
    #[tracing::instrument(skip_all, fields(domain = name.as_str(), index = index.name()))]
    pub fn reference_curve(
        &self,
        name: &DomainName,
        index: Index,
        from: f64,
        to: f64,
        step: f64,
    ) -> Result<ReferenceCurve, ServiceError> {
        let x = pitch_grid(from, to, step)?;
        let domain = self.domain_record(name.as_str())?;
        let reference = self
            .reference_state(name.as_str(), index, domain.data_version)?
            .and_then(|s| s.ready)
            .ok_or_else(|| {
                ServiceError::NotReady(format!(
                    "the {} reference of {name} is still being fitted",
                    index.name()
                ))
            })?;
        // The GP's own predictive distribution (method.md, eq. 1-2): mean
        // and the sd of an observation, noise included.
        let prediction = reference
            .model
            .predict(query(&x, &crate::domain::mission::DEFAULT_FEATURES)?.as_ref())?;
        let points = x
            .iter()
            .zip(prediction.mean.iter().zip(&prediction.variance))
            .map(|(x, (&mean, &variance))| ReferencePoint {
                x: x.clone(),
                mean,
                sd: variance.max(0.0).sqrt(),
            })
            .collect();
        Ok(ReferenceCurve {
            domain: name.clone(),
            index,
            data_version: reference.data_version,
            points,
        })
    }
}

/// The positions of the points no data surrounds (method.md §12).
fn extrapolated(support: &[PointSupport]) -> Vec<usize> {
    extrapolated_positions(support.iter().map(|s| s.extrapolated))
}

/// The pitch grid `from, from + step, ..., <= to`, bounded in size.
fn pitch_grid(from: f64, to: f64, step: f64) -> Result<Vec<Vec<f64>>, ServiceError> {
    if !(PITCH_RANGE.contains(&from) && PITCH_RANGE.contains(&to) && step.is_finite())
        || step <= 0.0
        || to < from
    {
        return Err(ServiceError::Invalid(format!(
            "curve needs from <= to in [-90, 90] and step > 0; got from={from}, to={to}, step={step}"
        )));
    }
    // Counted in f64 first: a tiny step makes more points than usize holds.
    let count = ((to - from) / step + 1e-9).floor() + 1.0;
    if count > MAX_QUERY_POINTS as f64 {
        return Err(ServiceError::TooLarge(format!(
            "step {step:e} gives {count:.3e} curve points from {from} to {to}; at most {MAX_QUERY_POINTS}: widen the step"
        )));
    }
    let n = count as usize;
    Ok((0..n).map(|i| vec![from + step * i as f64]).collect())
}

/// The features of a curve other than pitch, held fixed along it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CurveInputs {
    /// Roll (degrees), for a mission that models it.
    pub roll_deg: Option<f64>,
    /// Roughness (m), for a mission that models it.
    pub roughness_m: Option<f64>,
    /// Whether each point lists its mixture's components.
    pub detail: PointDetail,
}

impl CurveInputs {
    /// `pitch` points extended by the mission's other features; one given
    /// that the mission does not model is refused.
    pub(super) fn points(
        &self,
        pitch: Vec<Vec<f64>>,
        features: &[Feature],
    ) -> Result<Vec<Vec<f64>>, ServiceError> {
        let given = [
            (Feature::RollDeg, self.roll_deg),
            (Feature::RoughnessM, self.roughness_m),
        ];
        if let Some((f, _)) = given
            .iter()
            .find(|(f, v)| v.is_some() && !features.contains(f))
        {
            return Err(ServiceError::Invalid(format!(
                "{}: the mission does not model it (its features: {})",
                f.name(),
                names(features)
            )));
        }
        let extra: Vec<f64> = features
            .iter()
            .filter(|f| **f != Feature::PitchDeg)
            .map(|f| {
                given
                    .iter()
                    .find(|(g, _)| g == f)
                    .and_then(|(_, v)| *v)
                    .unwrap_or(0.0)
            })
            .collect();
        Ok(pitch
            .into_iter()
            .map(|mut p| {
                p.extend(&extra);
                p
            })
            .collect())
    }
}

fn names(features: &[Feature]) -> String {
    features
        .iter()
        .map(|f| f.name())
        .collect::<Vec<_>>()
        .join(", ")
}

fn query(x: &[Vec<f64>], features: &[Feature]) -> Result<faer::Mat<f64>, ServiceError> {
    if x.len() > MAX_QUERY_POINTS {
        return Err(ServiceError::TooLarge(format!(
            "{} query points; at most {MAX_QUERY_POINTS}: split the query",
            x.len()
        )));
    }
    if x.is_empty() {
        return Err(FieldError::new("x", "no query points").into());
    }
    if let Some(i) = x.iter().position(|r| r.len() != features.len()) {
        return Err(FieldError::new(
            format!("x[{i}]"),
            format!(
                "query point {i} has {} values; each point is [{}]",
                x[i].len(),
                names(features)
            ),
        )
        .into());
    }
    if let Some(i) = x.iter().position(|r| r.iter().any(|v| !v.is_finite())) {
        return Err(FieldError::new(
            format!("x[{i}]"),
            format!("query point {i} has a value that is not finite"),
        )
        .into());
    }
    if let Some(i) = x.iter().position(|r| !PITCH_RANGE.contains(&r[0])) {
        return Err(FieldError::new(
            format!("x[{i}][0]"),
            format!(
                "query point {i} has pitch {} outside [{}, {}] degrees",
                x[i][0],
                PITCH_RANGE.start(),
                PITCH_RANGE.end()
            ),
        )
        .into());
    }
    Ok(points(x)?)
}

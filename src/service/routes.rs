//! Routes: the risk, time and energy of a whole route from the current
//! model versions (method.md §11), never waiting for training.

use std::sync::Arc;

use faer::Mat;

use crate::domain::query::OnExtrapolation;
use crate::domain::route::{NamedRoute, RouteQuery, TerrainRef};
use crate::domain::{FieldError, MissionId};
use crate::samples::{Feature, Index};
use travd_engine::base::support::{PointSupport, own_support};
use travd_engine::mixture::gaussian_mixture::Mixture;
use travd_engine::mixture::joint_mixture::JointMixture;
use travd_engine::mixture::mstgpr::MsTgpr;
use travd_engine::route::{Segment, Terrain, evaluate};

use super::Service;
use super::error::ServiceError;
use super::references::Reference;
use super::route_views::{RouteAnswer, RouteComparison, TerrainModels, TerrainShareView};

/// One index of one terrain: its joint predictive and the version that
/// gave it.
struct Predictive {
    joint: JointMixture,
    version: u64,
    /// Where each point stands on the terrain's data (method.md §12).
    support: Vec<PointSupport>,
}

impl Service {
    /// Evaluates a route for mission `id`: segments on the mission's
    /// surface unless they name other terrains.
    #[tracing::instrument(skip_all, fields(mission = id.as_str(), segments = q.segments.len()))]
    pub fn evaluate_route(
        &self,
        id: &MissionId,
        q: &RouteQuery,
    ) -> Result<RouteAnswer, ServiceError> {
        self.evaluate_route_of(id, q, true)
    }

    /// [`Self::evaluate_route`], with the power models (and so energy)
    /// left out unless `with_power`: what a search that judges risk and
    /// time alone need not draw.
    pub(super) fn evaluate_route_of(
        &self,
        id: &MissionId,
        q: &RouteQuery,
        with_power: bool,
    ) -> Result<RouteAnswer, ServiceError> {
        let mission = self.mission(id)?;
        let (segments, refs) = engine_segments(q, &TerrainRef::Mission(id.clone()));
        let points = segment_points(q, &mission.features)?;
        let d = mission.features.len();
        // Slip at the segment's inputs; a descent's power is taken at level
        // ground, its braking powered as rolling is (method.md §11.2).
        let slip_x = Mat::from_fn(points.len(), d, |i, j| points[i][j]);
        let power_x = Mat::from_fn(points.len(), d, |i, j| {
            if j == 0 {
                points[i][0].max(0.0)
            } else {
                points[i][j]
            }
        });
        let mut terrains = Vec::new();
        let mut models = Vec::new();
        let mut supports = Vec::new();
        for r in &refs {
            let slip = self
                .terrain_predictive(r, &mission.features, Index::Slip, &slip_x)?
                .ok_or_else(|| {
                    ServiceError::Invalid(format!("{} has no slip model", describe(r)))
                })?;
            let power = with_power
                .then(|| self.terrain_predictive(r, &mission.features, Index::Power, &power_x))
                .transpose()?
                .flatten();
            models.push(TerrainModels {
                terrain: TerrainShareView::of(r, 1.0),
                slip_version: slip.version,
                power_version: power.as_ref().map(|p| p.version),
            });
            let (power_joint, power_support) = power.map(|p| (p.joint, p.support)).unzip();
            supports.push((slip.support, power_support));
            terrains.push(Terrain {
                slip: slip.joint,
                power: power_joint,
            });
        }
        let support: Vec<Option<PointSupport>> = segments
            .iter()
            .enumerate()
            .map(|(i, s)| segment_support(i, s, &supports))
            .collect();
        // Refused before the draws: the support needs only the predictives.
        if q.on_extrapolation == OnExtrapolation::Refuse
            && let Some(i) = support
                .iter()
                .position(|s| s.is_some_and(|s| s.extrapolated))
        {
            return Err(ServiceError::Extrapolated(FieldError::new(
                format!("segments[{i}]"),
                format!(
                    "segment {i} at {} degrees lies outside the target's samples and every source's data",
                    q.segments[i].pitch_deg
                ),
            )));
        }
        let evaluation = evaluate(&segments, &terrains, &q.settings)?;
        Ok(RouteAnswer::of(mission.id, models, q, evaluation, support))
    }

    /// Evaluates each of `routes` for mission `id` and ranks them by risk,
    /// then energy, then time.
    #[tracing::instrument(skip_all, fields(mission = id.as_str(), routes = routes.len()))]
    pub fn compare_routes(
        &self,
        id: &MissionId,
        routes: &[NamedRoute],
    ) -> Result<RouteComparison, ServiceError> {
        let answers = routes
            .iter()
            .enumerate()
            .map(|(i, r)| match self.evaluate_route(id, &r.query) {
                Ok(answer) => Ok((r.name.clone(), answer)),
                Err(ServiceError::Extrapolated(f)) => Err(ServiceError::Extrapolated(
                    f.within(&format!("routes[{i}]")),
                )),
                Err(e) => Err(e),
            })
            .collect::<Result<_, ServiceError>>()?;
        Ok(RouteComparison::of(answers))
    }

    /// A terrain's joint predictive of `index` at `x`: `None` when the
    /// terrain does not model the index or (power only) has no fit yet.
    fn terrain_predictive(
        &self,
        terrain: &TerrainRef,
        features: &[crate::samples::Feature],
        index: Index,
        x: &Mat<f64>,
    ) -> Result<Option<Predictive>, ServiceError> {
        Ok(match self.terrain_model(terrain, features, index)? {
            None => None,
            Some(TerrainModel::Mission { model, version }) => Some(Predictive {
                joint: model.predict_joint(x.as_ref())?,
                version,
                support: model.support(x.as_ref()),
            }),
            Some(TerrainModel::Domain(reference)) => Some(Predictive {
                joint: JointMixture::single(reference.model.predict_joint(x.as_ref())?),
                version: reference.data_version,
                support: own_support(x.as_ref(), reference.model.support()),
            }),
        })
    }

    /// The model a terrain answers `index` with: `None` when the terrain
    /// does not model the index or (power only) has no fit yet; a slip
    /// model not ready is [`ServiceError::NotReady`].
    pub(super) fn terrain_model(
        &self,
        terrain: &TerrainRef,
        features: &[crate::samples::Feature],
        index: Index,
    ) -> Result<Option<TerrainModel>, ServiceError> {
        let not_ready = |why: String| match index {
            Index::Slip => Err(ServiceError::NotReady(why)),
            Index::Power => Ok(None),
        };
        match terrain {
            TerrainRef::Mission(id) => {
                let other = self.mission(id)?;
                if other.features != features {
                    return Err(ServiceError::Invalid(format!(
                        "mission {id} models other features than the asking mission"
                    )));
                }
                if !other.indices.contains_key(&index) {
                    return Ok(None);
                }
                let state = self.models.get(id.as_str(), index);
                let Some(model) = state.model.as_ref() else {
                    return not_ready(format!(
                        "{} model of mission {id}: {}",
                        index.name(),
                        state
                            .error
                            .as_deref()
                            .unwrap_or("no model has been trained yet")
                    ));
                };
                Ok(Some(TerrainModel::Mission {
                    model: model.clone(),
                    version: state.version,
                }))
            }
            TerrainRef::Domain(name) => {
                let domain = self.domain_record(name.as_str())?;
                let reference = if features == crate::domain::mission::DEFAULT_FEATURES {
                    self.reference_state(name.as_str(), index, domain.data_version)?
                        .and_then(|s| s.ready)
                } else {
                    // On other inputs a reference is fitted on first use.
                    match self.reference_on(name.as_str(), index, features) {
                        Ok(r) => Some(r),
                        Err(ServiceError::NotReady(_)) => None,
                        Err(e) => return Err(e),
                    }
                };
                let Some(reference) = reference else {
                    return not_ready(format!(
                        "the {} reference of {name} is still being fitted",
                        index.name()
                    ));
                };
                Ok(Some(TerrainModel::Domain(reference)))
            }
        }
    }
}

/// The model that answers for a terrain.
pub(super) enum TerrainModel {
    /// A mission's current MS-TGPR model.
    Mission {
        /// The model.
        model: Arc<MsTgpr>,
        /// Its version.
        version: u64,
    },
    /// A library domain's reference GPR.
    Domain(Reference),
}

impl TerrainModel {
    /// The predictive mixture at each row of `x`, of an observation
    /// (noise included) or of the latent function.
    pub(super) fn marginals(
        &self,
        x: &Mat<f64>,
        observed: bool,
    ) -> Result<Vec<Mixture>, ServiceError> {
        Ok(match self {
            Self::Mission { model, .. } => {
                let p = model.predict(x.as_ref())?;
                (0..x.nrows())
                    .map(|i| {
                        if observed {
                            p.observation(i)
                        } else {
                            p.latent(i)
                        }
                    })
                    .collect()
            }
            Self::Domain(r) => {
                let p = r.model.predict(x.as_ref())?;
                let variances = if observed {
                    &p.variance
                } else {
                    &p.latent_variance
                };
                p.mean
                    .iter()
                    .zip(variances)
                    .map(|(m, v)| Mixture {
                        weights: vec![1.0],
                        means: vec![*m],
                        variances: vec![*v],
                    })
                    .collect()
            }
        })
    }
}

/// The route's segments as the engine takes them, each terrain an index
/// into the returned list of the terrains the route touches, in order of
/// first appearance (a segment naming none is on `own`).
fn engine_segments(q: &RouteQuery, own: &TerrainRef) -> (Vec<Segment>, Vec<TerrainRef>) {
    let mut refs: Vec<TerrainRef> = Vec::new();
    let mut index_of = |t: &TerrainRef| match refs.iter().position(|r| r == t) {
        Some(at) => at,
        None => {
            refs.push(t.clone());
            refs.len() - 1
        }
    };
    let segments = q
        .segments
        .iter()
        .map(|s| Segment {
            length_m: s.length_m,
            descent: s.descent(),
            terrain: if s.terrain.is_empty() {
                vec![(index_of(own), 1.0)]
            } else {
                s.terrain
                    .iter()
                    .map(|t| (index_of(&t.terrain), t.probability))
                    .collect()
            },
        })
        .collect();
    (segments, refs)
}

/// Segment `i`'s support over the terrains it may be on (method.md §12.2):
/// the supported weight is the terrains' probability-weighted one, the
/// segment lies in the target box only when every terrain's does, and it
/// is extrapolated when any terrain's answer is. A climb takes its slip
/// model's, a descent (slip not predicted) its power model's, none when
/// no power model answers.
fn segment_support(
    i: usize,
    segment: &Segment,
    supports: &[(Vec<PointSupport>, Option<Vec<PointSupport>>)],
) -> Option<PointSupport> {
    let mut out = PointSupport {
        in_target_box: true,
        supported_weight: 0.0,
        extrapolated: false,
    };
    for &(terrain, probability) in segment.terrain.iter().filter(|(_, p)| *p > 0.0) {
        let (slip, power) = &supports[terrain];
        let s = if segment.descent {
            power.as_ref()?[i]
        } else {
            slip[i]
        };
        out.in_target_box &= s.in_target_box;
        out.supported_weight += probability * s.supported_weight;
        out.extrapolated |= s.extrapolated;
    }
    Some(out)
}

pub(super) fn describe(t: &TerrainRef) -> String {
    match t {
        TerrainRef::Mission(m) => format!("mission {m}"),
        TerrainRef::Domain(d) => format!("domain {d}"),
    }
}

/// Each segment's model inputs in the mission's feature order: a feature
/// the mission models must be given, one it does not is refused (it would
/// be silently ignored).
fn segment_points(q: &RouteQuery, features: &[Feature]) -> Result<Vec<Vec<f64>>, ServiceError> {
    q.segments
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let given = [
                (Feature::RollDeg, s.roll_deg),
                (Feature::RoughnessM, s.roughness_m),
            ];
            let mut point = vec![s.pitch_deg];
            for (feature, value) in given {
                let field = format!("segments[{i}].{}", feature.name());
                match (features.contains(&feature), value) {
                    (true, Some(v)) => point.push(v),
                    (true, None) => {
                        return Err(FieldError::new(field, "the mission models it: give it").into());
                    }
                    (false, Some(_)) => {
                        return Err(FieldError::new(
                            field,
                            "the mission does not model it; leave it out",
                        )
                        .into());
                    }
                    (false, None) => {}
                }
            }
            Ok(point)
        })
        .collect()
}

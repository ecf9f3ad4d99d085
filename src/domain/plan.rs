//! A planning query as mission control sends it (method.md §13): a map,
//! where to start and stop on it, a risk budget and what to minimise,
//! parsed into values that cannot be out of range, with every default
//! and limit of a plan declared here once.

use travd_engine::route::RouteSettings;

use super::field::FieldError;
use super::names::MapName;
use super::query::OnExtrapolation;
use super::route::SettingsDraft;

/// The budget when none is asked for: at most a 5% chance that some climb
/// of the route slips past the threshold.
pub const DEFAULT_MAX_P_UNSAFE: f64 = 0.05;

/// What a plan minimises among the paths that meet its budget.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// The route's median time.
    Time,
    /// The route's median energy (needs power models).
    Energy,
}

impl Objective {
    /// The wire name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Time => "time",
            Self::Energy => "energy",
        }
    }
}

/// A planner to compare with, instead of travd's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Baseline {
    /// Endo et al. (ICRA 2023): A* on each move's CVaR time, moves
    /// independent, a move infeasible when its slip's CVaR reaches 1; no
    /// risk budget in the search.
    Endo2023,
}

impl Baseline {
    /// The wire name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Endo2023 => "endo2023",
        }
    }
}

/// A point on a map (map units, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapPoint {
    /// x, growing east.
    pub x: f64,
    /// y, growing north.
    pub y: f64,
}

/// A parsed plan query.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanQuery {
    /// The map planned on.
    pub map: MapName,
    /// Where the rover is.
    pub start: MapPoint,
    /// Where it is to go.
    pub goal: MapPoint,
    /// The most the route's joint P(unsafe) may be, in (0, 1].
    pub max_p_unsafe: f64,
    /// What to minimise.
    pub objective: Objective,
    /// Speed, threshold, draws, seed and noise of each route's evaluation.
    pub settings: RouteSettings,
    /// Whether a path through extrapolated terrain is answered or refused.
    pub on_extrapolation: OnExtrapolation,
    /// Plan as this baseline does instead (the answer is judged alike).
    pub baseline: Option<Baseline>,
}

/// A plan query as a transport received it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlanDraft {
    /// The map's name.
    pub map: String,
    /// Start (x, y).
    pub start: (f64, f64),
    /// Goal (x, y).
    pub goal: (f64, f64),
    /// Risk budget (default [`DEFAULT_MAX_P_UNSAFE`]).
    pub max_p_unsafe: Option<f64>,
    /// `time` (default) or `energy`.
    pub objective: Option<String>,
    /// `endo2023` to plan as that baseline does.
    pub baseline: Option<String>,
    /// Speed, threshold, draws, seed, noise, extrapolation.
    pub settings: SettingsDraft,
}

impl PlanDraft {
    /// Parses the draft; the first bad field is named.
    pub fn parse(self) -> Result<PlanQuery, FieldError> {
        let map = MapName::parse("map", &self.map)?;
        let point = |field: &str, (x, y): (f64, f64)| {
            if x.is_finite() && y.is_finite() {
                Ok(MapPoint { x, y })
            } else {
                Err(FieldError::new(field, "must be a finite map point"))
            }
        };
        let (start, goal) = (point("start", self.start)?, point("goal", self.goal)?);
        let max_p_unsafe = self.max_p_unsafe.unwrap_or(DEFAULT_MAX_P_UNSAFE);
        if !(max_p_unsafe > 0.0 && max_p_unsafe <= 1.0) {
            return Err(FieldError::new(
                "max_p_unsafe",
                format!("must be in (0, 1], got {max_p_unsafe}"),
            ));
        }
        let objective = match self.objective.as_deref() {
            None | Some("time") => Objective::Time,
            Some("energy") => Objective::Energy,
            Some(other) => {
                return Err(FieldError::new(
                    "objective",
                    format!("{other:?} is neither \"time\" nor \"energy\""),
                ));
            }
        };
        let baseline = match self.baseline.as_deref() {
            None => None,
            Some("endo2023") => Some(Baseline::Endo2023),
            Some(other) => {
                return Err(FieldError::new(
                    "baseline",
                    format!("{other:?} is not a known planner (endo2023)"),
                ));
            }
        };
        let (settings, on_extrapolation) = self.settings.parse(0)?;
        Ok(PlanQuery {
            map,
            start,
            goal,
            max_p_unsafe,
            objective,
            settings,
            on_extrapolation,
            baseline,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draft() -> PlanDraft {
        PlanDraft {
            map: "rim".into(),
            start: (0.0, 0.0),
            goal: (10.0, 5.0),
            settings: SettingsDraft {
                speed_m_s: 0.05,
                ..SettingsDraft::default()
            },
            ..PlanDraft::default()
        }
    }

    #[test]
    fn a_plan_takes_the_declared_defaults() {
        let q = draft().parse().unwrap();
        assert_eq!(q.max_p_unsafe, DEFAULT_MAX_P_UNSAFE);
        assert_eq!(q.objective, Objective::Time);
        assert_eq!(q.goal, MapPoint { x: 10.0, y: 5.0 });
    }

    #[test]
    fn bad_plans_are_refused_naming_the_field() {
        let field = |d: PlanDraft| d.parse().unwrap_err().field;
        assert_eq!(
            field(PlanDraft {
                map: "../x".into(),
                ..draft()
            }),
            "map"
        );
        assert_eq!(
            field(PlanDraft {
                start: (f64::NAN, 0.0),
                ..draft()
            }),
            "start"
        );
        assert_eq!(
            field(PlanDraft {
                max_p_unsafe: Some(0.0),
                ..draft()
            }),
            "max_p_unsafe"
        );
        assert_eq!(
            field(PlanDraft {
                objective: Some("fun".into()),
                ..draft()
            }),
            "objective"
        );
        assert_eq!(
            field(PlanDraft {
                baseline: Some("dijkstra".into()),
                ..draft()
            }),
            "baseline"
        );
        let mut slow = draft();
        slow.settings.speed_m_s = 0.0;
        assert_eq!(field(slow), "speed_m_s");
    }
}

//! A request for where to sample next (method.md §14): the candidate
//! inputs, the inputs the mission cares about, the safety bound and how
//! many suggestions, parsed into values that cannot be out of range, with
//! every default and limit of a suggestion declared here once.

use crate::samples::PITCH_RANGE;

use super::field::FieldError;

/// Suggestions when none is asked for.
pub const DEFAULT_SUGGESTIONS: usize = 1;
/// Most suggestions one request may ask for.
pub const MAX_SUGGESTIONS: usize = 20;
/// Most candidate inputs one request may score.
pub const MAX_SAMPLING_CANDIDATES: usize = 200;
/// Most inputs of interest one request may name.
pub const MAX_INTEREST_POINTS: usize = 50;
/// The bound on a candidate's own P(y >= y_threshold) when none is asked
/// for: only slopes the model gives at most a 5% chance of failing on are
/// offered.
pub const DEFAULT_CANDIDATE_MAX_P_UNSAFE: f64 = 0.05;
/// The inputs of interest when none are named: the steep slopes a mission
/// is to drive, 10 to 30 degrees every degree.
pub const DEFAULT_INTEREST: SlopeRange = SlopeRange {
    from_deg: 10.0,
    to_deg: 30.0,
    step_deg: 1.0,
};

/// Pitches from `from_deg` to `to_deg` every `step_deg`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlopeRange {
    /// First pitch, degrees.
    pub from_deg: f64,
    /// Last pitch, degrees (at least `from_deg`).
    pub to_deg: f64,
    /// Step, degrees (positive).
    pub step_deg: f64,
}

impl SlopeRange {
    /// A range of at most `most` pitches inside the pitch range.
    fn parse(
        field: &str,
        (from, to, step): (f64, f64, f64),
        most: usize,
    ) -> Result<Self, FieldError> {
        if !(PITCH_RANGE.contains(&from) && PITCH_RANGE.contains(&to) && from <= to) {
            return Err(FieldError::new(
                field,
                format!("needs from <= to in [-90, 90] degrees, got from={from}, to={to}"),
            ));
        }
        if !(step.is_finite() && step > 0.0) {
            return Err(FieldError::new(
                format!("{field}.step"),
                format!("must be a positive number of degrees, got {step}"),
            ));
        }
        let range = Self {
            from_deg: from,
            to_deg: to,
            step_deg: step,
        };
        let count = range.count();
        if count > most as f64 {
            return Err(FieldError::new(
                format!("{field}.step"),
                format!("{step} degrees gives {count} slopes from {from} to {to}; at most {most}"),
            ));
        }
        Ok(range)
    }

    /// How many pitches, counted in f64: a tiny step makes more than
    /// usize holds.
    fn count(&self) -> f64 {
        ((self.to_deg - self.from_deg) / self.step_deg + 1e-9).floor() + 1.0
    }

    /// The pitches, in order.
    pub fn pitches(&self) -> Vec<f64> {
        (0..self.count() as usize)
            .map(|i| self.from_deg + self.step_deg * i as f64)
            .collect()
    }
}

/// A set of inputs: pitches along a range (the mission's other features
/// held at the request's values), or explicit points.
#[derive(Debug, Clone, PartialEq)]
pub enum Inputs {
    /// Pitches along a range.
    Slopes(SlopeRange),
    /// Points, one value per mission feature each.
    Points(Vec<Vec<f64>>),
}

impl Inputs {
    /// One of `slopes` or `points` (neither: `default`, when there is one).
    fn parse(
        field: &str,
        slopes: Option<(f64, f64, f64)>,
        points: Option<Vec<Vec<f64>>>,
        most: usize,
        default: Option<SlopeRange>,
    ) -> Result<Self, FieldError> {
        match (slopes, points) {
            (Some(_), Some(_)) => Err(FieldError::new(
                field,
                format!("give {field}_slopes or {field}_points, not both"),
            )),
            (Some(s), None) => Ok(Self::Slopes(SlopeRange::parse(
                &format!("{field}_slopes"),
                s,
                most,
            )?)),
            (None, Some(points)) => {
                let name = format!("{field}_points");
                if points.is_empty() || points.len() > most {
                    return Err(FieldError::new(
                        name,
                        format!("needs 1 to {most} points, got {}", points.len()),
                    ));
                }
                if let Some(i) = points.iter().position(|p| {
                    p.is_empty() || !p.iter().all(|v| v.is_finite()) || !PITCH_RANGE.contains(&p[0])
                }) {
                    return Err(FieldError::new(
                        format!("{name}[{i}]"),
                        "must be finite values, pitch first, in [-90, 90] degrees",
                    ));
                }
                Ok(Self::Points(points))
            }
            (None, None) => default.map(Self::Slopes).ok_or_else(|| {
                FieldError::new(field, format!("give {field}_slopes or {field}_points"))
            }),
        }
    }
}

/// A parsed request for suggestions.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplingQuery {
    /// Where the next sample may be taken.
    pub candidates: Inputs,
    /// Where the mission needs the model to be right.
    pub interest: Inputs,
    /// Roll held along a slope range, for a mission that models roll.
    pub roll_deg: Option<f64>,
    /// Roughness held along a slope range, for a mission that models it.
    pub roughness_m: Option<f64>,
    /// The most a candidate's own P(y >= y_threshold) may be, in (0, 1].
    pub max_p_unsafe: f64,
    /// The threshold of that probability; the index's default when `None`.
    pub y_threshold: Option<f64>,
    /// How many suggestions, 1 to [`MAX_SUGGESTIONS`].
    pub count: usize,
}

/// A request for suggestions as a transport received it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SamplingDraft {
    /// Candidate pitches (from, to, step).
    pub candidate_slopes: Option<(f64, f64, f64)>,
    /// Candidate points.
    pub candidate_points: Option<Vec<Vec<f64>>>,
    /// Pitches of interest (from, to, step).
    pub interest_slopes: Option<(f64, f64, f64)>,
    /// Points of interest.
    pub interest_points: Option<Vec<Vec<f64>>>,
    /// Roll along the slope ranges.
    pub roll_deg: Option<f64>,
    /// Roughness along the slope ranges.
    pub roughness_m: Option<f64>,
    /// Safety bound (default [`DEFAULT_CANDIDATE_MAX_P_UNSAFE`]).
    pub max_p_unsafe: Option<f64>,
    /// Threshold of the bound's probability.
    pub y_threshold: Option<f64>,
    /// How many (default [`DEFAULT_SUGGESTIONS`]).
    pub count: Option<u64>,
}

impl SamplingDraft {
    /// Parses the draft; the first bad field is named.
    pub fn parse(self) -> Result<SamplingQuery, FieldError> {
        let candidates = Inputs::parse(
            "candidate",
            self.candidate_slopes,
            self.candidate_points,
            MAX_SAMPLING_CANDIDATES,
            None,
        )?;
        let interest = Inputs::parse(
            "interest",
            self.interest_slopes,
            self.interest_points,
            MAX_INTEREST_POINTS,
            Some(DEFAULT_INTEREST),
        )?;
        let ranges = [&candidates, &interest]
            .iter()
            .any(|set| matches!(set, Inputs::Slopes(_)));
        for (field, given) in [
            ("roll_deg", self.roll_deg),
            ("roughness_m", self.roughness_m),
        ] {
            if given.is_some() && !ranges {
                return Err(FieldError::new(
                    field,
                    "is held along a slope range, and both inputs here are points: give it in each point",
                ));
            }
        }
        let finite = |field: &str, v: Option<f64>| match v {
            Some(x) if !x.is_finite() => Err(FieldError::new(field, "must be finite")),
            _ => Ok(v),
        };
        let max_p_unsafe = self.max_p_unsafe.unwrap_or(DEFAULT_CANDIDATE_MAX_P_UNSAFE);
        if !(max_p_unsafe > 0.0 && max_p_unsafe <= 1.0) {
            return Err(FieldError::new(
                "max_p_unsafe",
                format!("must be in (0, 1], got {max_p_unsafe}"),
            ));
        }
        let count = self.count.unwrap_or(DEFAULT_SUGGESTIONS as u64);
        if !(1..=MAX_SUGGESTIONS as u64).contains(&count) {
            return Err(FieldError::new(
                "count",
                format!("must be 1 to {MAX_SUGGESTIONS}, got {count}"),
            ));
        }
        Ok(SamplingQuery {
            candidates,
            interest,
            roll_deg: finite("roll_deg", self.roll_deg)?,
            roughness_m: finite("roughness_m", self.roughness_m)?,
            max_p_unsafe,
            y_threshold: finite("y_threshold", self.y_threshold)?,
            count: count as usize,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draft() -> SamplingDraft {
        SamplingDraft {
            candidate_slopes: Some((0.0, 12.0, 0.5)),
            ..SamplingDraft::default()
        }
    }

    #[test]
    fn a_request_takes_the_declared_defaults() {
        let q = draft().parse().unwrap();
        assert_eq!(q.interest, Inputs::Slopes(DEFAULT_INTEREST));
        assert_eq!(q.max_p_unsafe, DEFAULT_CANDIDATE_MAX_P_UNSAFE);
        assert_eq!(q.count, DEFAULT_SUGGESTIONS);
        let Inputs::Slopes(range) = q.candidates else {
            panic!("{q:?}")
        };
        assert_eq!(range.pitches().len(), 25);
        assert_eq!(range.pitches()[24], 12.0);
        assert_eq!(DEFAULT_INTEREST.pitches().len(), 21);
    }

    #[test]
    fn bad_requests_are_refused_naming_the_field() {
        let field = |d: SamplingDraft| d.parse().unwrap_err().field;
        assert_eq!(field(SamplingDraft::default()), "candidate");
        assert_eq!(
            field(SamplingDraft {
                candidate_points: Some(vec![vec![1.0]]),
                ..draft()
            }),
            "candidate"
        );
        assert_eq!(
            field(SamplingDraft {
                candidate_slopes: Some((0.0, 12.0, 0.01)),
                ..draft()
            }),
            "candidate_slopes.step"
        );
        assert_eq!(
            field(SamplingDraft {
                candidate_slopes: Some((5.0, 1.0, 1.0)),
                ..draft()
            }),
            "candidate_slopes"
        );
        assert_eq!(
            field(SamplingDraft {
                candidate_slopes: None,
                candidate_points: Some(vec![vec![1.0], vec![f64::NAN]]),
                ..draft()
            }),
            "candidate_points[1]"
        );
        assert_eq!(
            field(SamplingDraft {
                interest_points: Some(vec![vec![20.0]; MAX_INTEREST_POINTS + 1]),
                ..draft()
            }),
            "interest_points"
        );
        assert_eq!(
            field(SamplingDraft {
                max_p_unsafe: Some(0.0),
                ..draft()
            }),
            "max_p_unsafe"
        );
        assert_eq!(
            field(SamplingDraft {
                count: Some(0),
                ..draft()
            }),
            "count"
        );
        assert_eq!(
            field(SamplingDraft {
                y_threshold: Some(f64::INFINITY),
                ..draft()
            }),
            "y_threshold"
        );
        let points = SamplingDraft {
            candidate_slopes: None,
            candidate_points: Some(vec![vec![4.0, 0.0]]),
            interest_points: Some(vec![vec![20.0, 0.0]]),
            ..draft()
        };
        assert_eq!(
            field(SamplingDraft {
                roll_deg: Some(3.0),
                ..points.clone()
            }),
            "roll_deg"
        );
        assert!(points.parse().is_ok());
    }
}

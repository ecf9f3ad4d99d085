//! A route's risk, time and energy (method.md §11): the joint predictive of
//! slip and power over its segments, Monte Carlo over the route as a
//! whole, exact mixture quantiles per segment.

mod draws;

use crate::base::error::{EngineError, Result};
use crate::mixture::gaussian_mixture::Mixture;
use crate::mixture::joint_mixture::JointMixture;

use draws::{draw_route, segment_energy, spread, upper_cvar};

/// Slip at or above this the rover is stuck: it no longer advances, so
/// the segment's time and energy are infinite (method.md §11.2).
pub const STUCK_SLIP: f64 = 1.0;

/// Monte Carlo draws of a route when a request names none: the binomial
/// standard error of a probability is at most `0.5 / sqrt(N)`, 0.0035.
pub const DEFAULT_SAMPLES: usize = 20_000;

/// Central probability of every interval a route evaluation reports.
pub const INTERVAL_LEVEL: f64 = 0.95;

/// One segment as the engine sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Length driven (m), positive.
    pub length_m: f64,
    /// A descent (negative pitch): braked at the commanded speed, slip not
    /// predicted (method.md §11.2).
    pub descent: bool,
    /// The terrains it may be on: (index into the route's terrains,
    /// probability), probabilities summing to 1.
    pub terrain: Vec<(usize, f64)>,
}

/// One terrain's joint predictives over all of the route's segments, in
/// route order.
#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    /// Slip.
    pub slip: JointMixture,
    /// Power (W); a route whose terrains lack one has no energy figures.
    pub power: Option<JointMixture>,
}

/// Whether the route's slip and power are of an observation (a window's
/// measurement, noise included: what the point risk uses) or the latent
/// function.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Noise {
    /// Each segment's value is an observation, with its own noise.
    Observed,
    /// Noise left out: the model's belief about the surface itself.
    Latent,
}

impl Noise {
    fn observed(self) -> bool {
        self == Self::Observed
    }
}

/// What is asked of a route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RouteSettings {
    /// Commanded speed (m/s), positive.
    pub speed_m_s: f64,
    /// Slip a segment must not reach.
    pub y_threshold: f64,
    /// Energy the route may use (J), if there is a limit.
    pub energy_budget_j: Option<f64>,
    /// CVaR level of the route's time, in (0, 1): the mean of the worst
    /// (1 - alpha) share.
    pub cvar_alpha: f64,
    /// Monte Carlo draws of the whole route.
    pub samples: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// Observation or latent values.
    pub noise: Noise,
}

/// A quantity's median and central [`INTERVAL_LEVEL`] interval; infinite
/// where the rover is stuck.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// Median.
    pub median: f64,
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

/// A predicted index at one segment: the mixture's mean and central
/// interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IndexSpread {
    /// Mean.
    pub mean: f64,
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

/// One segment's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentEvaluation {
    /// Slip (none on a descent).
    pub slip: Option<IndexSpread>,
    /// P(slip >= y_threshold), exact from the segment's mixture (0 on a
    /// descent).
    pub p_risk: f64,
    /// P(slip >= [`STUCK_SLIP`]).
    pub p_stuck: f64,
    /// Power (W).
    pub power: Option<IndexSpread>,
    /// Time (s): exact, the slip quantiles mapped through the time model.
    pub time_s: Spread,
    /// `length / (speed (1 - E[slip]))`: the time at the mean slip (Endo
    /// et al.'s plug-in cost; the mean time itself is infinite, §11.2).
    pub time_at_mean_slip_s: f64,
    /// Energy (J), by Monte Carlo of the segment's terrain, then that
    /// terrain's slip and power.
    pub energy_j: Option<Spread>,
}

/// A Monte Carlo probability and its standard error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The share of draws.
    pub p: f64,
    /// `sqrt(p (1 - p) / N)`.
    pub standard_error: f64,
}

impl Estimate {
    fn of(count: usize, n: usize) -> Self {
        let p = count as f64 / n as f64;
        Self {
            p,
            standard_error: (p * (1.0 - p) / n as f64).sqrt(),
        }
    }
}

/// The route's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteEvaluation {
    /// Per segment, in order.
    pub segments: Vec<SegmentEvaluation>,
    /// P(no climb's slip reaches y_threshold), from the joint predictive.
    pub p_safe: Estimate,
    /// P(some segment's slip reaches [`STUCK_SLIP`]).
    pub p_stuck: Estimate,
    /// Total time (s).
    pub time_s: Spread,
    /// CVaR of the total time at `cvar_alpha` (infinite when a stuck draw
    /// is in the tail).
    pub time_cvar_s: f64,
    /// Total energy (J).
    pub energy_j: Option<Spread>,
    /// P(total energy > budget).
    pub p_over_budget: Option<Estimate>,
    /// The climb with the highest `p_risk`.
    pub riskiest_segment: Option<usize>,
}

/// Evaluates `segments` on `terrains` (method.md §11).
pub fn evaluate(
    segments: &[Segment],
    terrains: &[Terrain],
    settings: &RouteSettings,
) -> Result<RouteEvaluation> {
    check(segments, terrains, settings)?;
    let with_energy = terrains.iter().all(|t| t.power.is_some());
    let per_segment: Vec<SegmentEvaluation> = segments
        .iter()
        .enumerate()
        .map(|(j, s)| segment(j, s, terrains, settings, with_energy))
        .collect();
    let draws = draw_route(segments, terrains, settings, with_energy);
    let n = settings.samples;
    let riskiest_segment = segments
        .iter()
        .zip(&per_segment)
        .enumerate()
        .filter(|(_, (s, _))| !s.descent)
        .max_by(|a, b| a.1.1.p_risk.total_cmp(&b.1.1.p_risk))
        .map(|(j, _)| j);
    let mut time = draws.time;
    time.sort_by(f64::total_cmp);
    let energy = draws.energy.map(|mut e| {
        e.sort_by(f64::total_cmp);
        e
    });
    let p_over_budget = energy.as_ref().zip(settings.energy_budget_j).map(|(e, b)| {
        let over = e.iter().filter(|&&v| v > b).count();
        Estimate::of(over, n)
    });
    Ok(RouteEvaluation {
        segments: per_segment,
        p_safe: Estimate::of(draws.safe, n),
        p_stuck: Estimate::of(draws.stuck, n),
        time_s: spread(&time),
        time_cvar_s: upper_cvar(&time, settings.cvar_alpha),
        energy_j: energy.as_deref().map(spread),
        p_over_budget,
        riskiest_segment,
    })
}

fn invalid(name: &'static str, reason: String) -> EngineError {
    EngineError::InvalidParameter { name, reason }
}

fn check(segments: &[Segment], terrains: &[Terrain], settings: &RouteSettings) -> Result<()> {
    if segments.is_empty() {
        return Err(invalid("segments", "a route needs at least one".into()));
    }
    if !(settings.speed_m_s.is_finite() && settings.speed_m_s > 0.0) {
        return Err(invalid(
            "speed",
            format!("must be positive, got {}", settings.speed_m_s),
        ));
    }
    if !(settings.cvar_alpha > 0.0 && settings.cvar_alpha < 1.0) {
        return Err(invalid(
            "cvar_alpha",
            format!("must be in (0, 1), got {}", settings.cvar_alpha),
        ));
    }
    if settings.samples == 0 {
        return Err(invalid("samples", "need at least one draw".into()));
    }
    for (j, s) in segments.iter().enumerate() {
        if !(s.length_m.is_finite() && s.length_m > 0.0) {
            return Err(invalid(
                "length_m",
                format!("segment {j}: must be positive, got {}", s.length_m),
            ));
        }
        let total: f64 = s.terrain.iter().map(|t| t.1).sum();
        if s.terrain.is_empty()
            || s.terrain
                .iter()
                .any(|&(t, p)| t >= terrains.len() || !(p.is_finite() && p >= 0.0))
            || (total - 1.0).abs() > 1e-9
        {
            return Err(invalid(
                "terrain",
                format!("segment {j}: needs known terrains with probabilities summing to 1"),
            ));
        }
    }
    for t in terrains {
        let n = [Some(&t.slip), t.power.as_ref()]
            .into_iter()
            .flatten()
            .map(JointMixture::len);
        if let Some(bad) = n.into_iter().find(|&n| n != segments.len()) {
            return Err(EngineError::DimensionMismatch {
                what: "terrain predictive points (one per segment)",
                expected: segments.len(),
                got: bad,
            });
        }
    }
    Ok(())
}

/// The time model (method.md §11.2): a climb at slip `s` advances at
/// `speed (1 - s)`; a descent is braked at the commanded speed.
fn segment_time(length_m: f64, speed: f64, descent: bool, slip: f64) -> f64 {
    if descent {
        length_m / speed
    } else if slip >= STUCK_SLIP {
        f64::INFINITY
    } else {
        length_m / (speed * (1.0 - slip))
    }
}

/// Segment j's marginal mixture of one index over its terrains.
fn marginal(
    j: usize,
    s: &Segment,
    terrains: &[Terrain],
    pick: impl Fn(&Terrain) -> Option<&JointMixture>,
    observed: bool,
) -> Option<Mixture> {
    let mut out = Mixture {
        weights: Vec::new(),
        means: Vec::new(),
        variances: Vec::new(),
    };
    for &(t, p) in &s.terrain {
        let m = pick(&terrains[t])?.marginal(j, observed);
        out.weights.extend(m.weights.iter().map(|w| w * p));
        out.means.extend(m.means);
        out.variances.extend(m.variances);
    }
    Some(out)
}

fn index_spread(m: &Mixture) -> IndexSpread {
    let (lower, upper) = m.central_interval(INTERVAL_LEVEL);
    IndexSpread {
        mean: m.mean(),
        lower,
        upper,
    }
}

fn segment(
    j: usize,
    s: &Segment,
    terrains: &[Terrain],
    settings: &RouteSettings,
    with_energy: bool,
) -> SegmentEvaluation {
    let observed = settings.noise.observed();
    let slip = marginal(j, s, terrains, |t| Some(&t.slip), observed);
    let power = marginal(j, s, terrains, |t| t.power.as_ref(), observed);
    let speed = settings.speed_m_s;
    let time = |q: f64| segment_time(s.length_m, speed, s.descent, q);
    let time_at_mean_slip_s = match (&slip, s.descent) {
        (Some(m), false) => time(m.mean()),
        _ => time(0.0),
    };
    let (slip_spread, p_risk, p_stuck, time_s) = match (&slip, s.descent) {
        (Some(m), false) => {
            let (lo, hi) = m.central_interval(INTERVAL_LEVEL);
            // Time increases with slip, so its quantiles are the slip's.
            let time_s = Spread {
                median: time(m.quantile(0.5)),
                lower: time(lo),
                upper: time(hi),
            };
            (
                Some(index_spread(m)),
                m.sf(settings.y_threshold),
                m.sf(STUCK_SLIP),
                time_s,
            )
        }
        _ => {
            let t = time(0.0);
            (
                None,
                0.0,
                0.0,
                Spread {
                    median: t,
                    lower: t,
                    upper: t,
                },
            )
        }
    };
    let energy_j = if with_energy {
        segment_energy(j, s, terrains, settings)
    } else {
        None
    };
    SegmentEvaluation {
        slip: slip_spread,
        p_risk,
        p_stuck,
        power: power.as_ref().map(index_spread),
        time_s,
        time_at_mean_slip_s,
        energy_j,
    }
}

#[cfg(test)]
mod tests;

//! The sigma_T searches of the calibrated methods (method.md §5, §8.5): the
//! whole grid refined between the best value's neighbours, or a bracket
//! around a warm start narrowed by parabolic steps.

use crate::base::parallel::parallel_map;
use crate::learning::calibrated::maximize_bounded;

/// A search around a warm start stops when its step in log sigma_T is
/// below this (0.1% of sigma_T): the CV objective's curvature grows with
/// the samples, and at 1% a 450-sample target's was 0.01 nats short.
const LOCAL_TOLERANCE: f64 = 1e-3;
/// Most parabolic steps of a search around a warm start.
const LOCAL_STEPS: usize = 8;

/// The grid's step in log sigma_T (its mean over the grid); `None` for a
/// grid of one value.
pub(crate) fn grid_step(sigmas: &[f64]) -> Option<f64> {
    let (lo, hi) = sigmas.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &s| {
        (lo.min(s), hi.max(s))
    });
    (sigmas.len() > 1 && hi > lo).then(|| (hi / lo).ln() / (sigmas.len() - 1) as f64)
}

/// The sigma_T maximising `objective` within `step` (log sigma) of `start`
/// (method.md §8.5): the objective at `start` and one step either side,
/// then successive parabolic interpolation in log sigma_T inside that
/// bracket until a step is below [`LOCAL_TOLERANCE`]. `None` when the
/// bracket holds no interior maximum (`start` beaten by an end, or not
/// finite): the optimum may have moved beyond it.
pub(crate) fn sigma_around(
    start: f64,
    step: f64,
    threads: usize,
    objective: &(impl Fn(f64) -> f64 + Sync),
) -> Option<f64> {
    let (lo, mid, hi) = (start.ln() - step, start.ln(), start.ln() + step);
    let values = parallel_map(vec![lo.exp(), start, hi.exp()], threads, objective);
    if !(values[1].is_finite() && values[1] >= values[0] && values[1] >= values[2]) {
        return None;
    }
    // (a, b, c) in log sigma_T with b the best so far: every step keeps the
    // maximum bracketed.
    let mut bracket = [(lo, values[0]), (mid, values[1]), (hi, values[2])];
    for _ in 0..LOCAL_STEPS {
        let [(a, fa), (b, fb), (c, fc)] = bracket;
        let (p, q) = ((b - a) * (fb - fc), (b - c) * (fb - fa));
        let denominator = p - q;
        if denominator.abs() <= f64::EPSILON * (p.abs() + q.abs()) {
            break;
        }
        let x = b - 0.5 * ((b - a) * p - (b - c) * q) / denominator;
        if !(x > a && x < c) || (x - b).abs() < LOCAL_TOLERANCE {
            break;
        }
        let fx = objective(x.exp());
        if !fx.is_finite() {
            break;
        }
        bracket = match (x < b, fx >= fb) {
            (true, true) => [(a, fa), (x, fx), (b, fb)],
            (true, false) => [(x, fx), (b, fb), (c, fc)],
            (false, true) => [(b, fb), (x, fx), (c, fc)],
            (false, false) => [(a, fa), (b, fb), (x, fx)],
        };
    }
    Some(bracket[1].0.exp())
}

/// The sigma_T maximising `objective`: the best grid value, then a bounded
/// search between its grid neighbours (in log sigma). `None` when no grid
/// value gives a finite objective.
pub(crate) fn best_sigma(
    sigmas: &[f64],
    threads: usize,
    objective: impl Fn(f64) -> f64 + Sync,
) -> Option<f64> {
    let values = parallel_map(sigmas.to_vec(), threads, &objective);
    let (k, _) = values
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .fold(None, |best: Option<(usize, f64)>, (k, &v)| match best {
            Some((_, b)) if b >= v => best,
            _ => Some((k, v)),
        })?;
    let lo = sigmas[k.saturating_sub(1)].min(sigmas[k]).ln();
    let hi = sigmas[(k + 1).min(sigmas.len() - 1)].max(sigmas[k]).ln();
    let (log_sigma, v) = maximize_bounded(|ls| objective(ls.exp()), lo, hi);
    Some(if v >= values[k] {
        log_sigma.exp()
    } else {
        sigmas[k]
    })
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};

    use super::*;

    /// `sigma_around` on `f` from `start`: its answer and the evaluations
    /// it spent.
    fn around(f: impl Fn(f64) -> f64 + Sync, start: f64, step: f64) -> (Option<f64>, usize) {
        let calls = AtomicUsize::new(0);
        let counted = |s: f64| {
            calls.fetch_add(1, Ordering::Relaxed);
            f(s)
        };
        let found = sigma_around(start, step, 1, &counted);
        (found, calls.load(Ordering::Relaxed))
    }

    /// A parabola in log sigma_T is maximised by its first step, which the
    /// next step confirms: four evaluations, the vertex to rounding.
    #[test]
    fn a_parabola_in_log_sigma_is_found_in_one_step() {
        let (found, calls) = around(|s| -(s.ln() - 0.05f64.ln()).powi(2), 0.052, 0.3);
        let found = found.expect("the maximum is inside the bracket");
        assert!((found / 0.05 - 1.0).abs() < 1e-12, "{found}");
        assert_eq!(calls, 4);
    }

    /// A smooth unimodal objective that is not a parabola: within the 1%
    /// tolerance of its maximum, in fewer evaluations than the bracket's
    /// three and every allowed step.
    #[test]
    fn a_smooth_maximum_is_found_to_the_tolerance() {
        let peak = 0.04f64;
        let (found, calls) = around(|s| -(s.ln() - peak.ln()).cosh(), 0.043, 0.35);
        let found = found.expect("the maximum is inside the bracket");
        assert!((found / peak).ln().abs() < LOCAL_TOLERANCE, "{found}");
        assert!(calls < 3 + LOCAL_STEPS, "{calls} evaluations");
    }

    /// A maximum beyond the bracket: the bracket's end beats its start,
    /// and the search says it cannot answer.
    #[test]
    fn a_maximum_beyond_the_bracket_is_not_claimed() {
        let (found, calls) = around(|s| -(s.ln() - 0.5f64.ln()).powi(2), 0.05, 0.3);
        assert_eq!(found, None);
        assert_eq!(calls, 3);
        let (found, _) = around(|_| f64::NEG_INFINITY, 0.05, 0.3);
        assert_eq!(found, None);
    }
}

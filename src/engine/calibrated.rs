//! Learning methods beyond the paper's random search (issue 5), on the same
//! CV densities of method.md §5/§8:
//!
//! - `refined`: the paper's objective (eq. 15 with softmax(lam) weights),
//!   its random-search optimum refined by coordinate ascent: a bounded 1-D
//!   search per lam_i (lam = 1 reachable) and one over log sigma_T.
//! - `stacking`: each lam_i maximises its own component's CV log-likelihood
//!   (bounded 1-D search); the weights maximise the CV log score of the
//!   mixture over the simplex (stacking of predictive distributions, Yao,
//!   Vehtari, Simpson & Gelman 2018), by EM, which is monotone and reaches
//!   the maximum of this concave problem.
//! - `pseudo_bma`: the same lam_i; weights proportional to exp(CV elpd_i).
//!
//! The lam_th guard applies to all: a source whose lam_i is below it has
//! weight 0.

use serde::{Deserialize, Serialize};

use super::cv::ComponentCv;
use super::mixture::log_sum_exp;

/// Which learning method made a model.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum LearningMethod {
    /// The paper: random search over lam, grid over sigma_T, softmax weights.
    #[default]
    Paper,
    /// The paper's objective, refined continuously after the random search.
    Refined,
    /// Per-source lam by CV, stacking weights.
    Stacking,
    /// Per-source lam by CV, pseudo-BMA weights.
    PseudoBma,
    /// lam marginalised: each source a mixture over a lam quadrature grid
    /// on [lam_th, 1], weighted by its CV likelihood; sources by pseudo-BMA
    /// on their marginal CV likelihood.
    Marginal,
}

impl LearningMethod {
    /// Every method, the paper's first.
    pub const ALL: [Self; 5] = [
        Self::Paper,
        Self::Refined,
        Self::Stacking,
        Self::PseudoBma,
        Self::Marginal,
    ];

    /// The name used in files, flags and APIs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Refined => "refined",
            Self::Stacking => "stacking",
            Self::PseudoBma => "pseudo_bma",
            Self::Marginal => "marginal",
        }
    }

    /// Parses a name.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// The method `travd learn` and new missions use unless told otherwise,
/// chosen by the leave-one-surface-out protocol (README, "Calibrated
/// transfer"): `marginal` beat the paper's LOGLIK on 8 of 9 slip targets.
pub const RECOMMENDED: LearningMethod = LearningMethod::Marginal;

/// Grid points of the bounded 1-D search before the golden-section step.
const GRID: usize = 21;
/// Width of the final bracket.
const TOLERANCE: f64 = 1e-4;

/// Maximises `f` on `[lo, hi]`: a uniform grid including both ends, then
/// golden-section search in the bracket around the best grid point. Returns
/// the best point seen (an end is reachable) and its value.
pub fn maximize_bounded(mut f: impl FnMut(f64) -> f64, lo: f64, hi: f64) -> (f64, f64) {
    let step = (hi - lo) / (GRID - 1) as f64;
    let mut best = (lo, f(lo));
    for i in 1..GRID {
        let x = if i == GRID - 1 {
            hi
        } else {
            lo + step * i as f64
        };
        let v = f(x);
        if v > best.1 {
            best = (x, v);
        }
    }
    let (mut a, mut b) = ((best.0 - step).max(lo), (best.0 + step).min(hi));
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    let mut c = b - ratio * (b - a);
    let mut d = a + ratio * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    while b - a > TOLERANCE {
        if fc >= fd {
            b = d;
            (d, fd) = (c, fc);
            c = b - ratio * (b - a);
            fc = f(c);
        } else {
            a = c;
            (c, fc) = (d, fd);
            d = a + ratio * (b - a);
            fd = f(d);
        }
    }
    for (x, v) in [(c, fc), (d, fd)] {
        if v > best.1 {
            best = (x, v);
        }
    }
    best
}

/// eq. 15 for given weights: `sum_j log sum_i w_i p_i(y_j)`, over the
/// components with positive weight.
pub fn weighted_objective(weights: &[f64], log_densities: &[Vec<f64>]) -> f64 {
    let used: Vec<(f64, &Vec<f64>)> = weights
        .iter()
        .zip(log_densities)
        .filter(|(w, _)| **w > 0.0)
        .map(|(w, ld)| (w.ln(), ld))
        .collect();
    let Some(first) = used.first() else {
        return f64::NEG_INFINITY;
    };
    (0..first.1.len())
        .map(|j| {
            let terms: Vec<f64> = used.iter().map(|(lw, ld)| lw + ld[j]).collect();
            log_sum_exp(&terms)
        })
        .sum()
}

/// Stacking weights: the point of the simplex maximising
/// `sum_j log sum_i w_i p_i(y_j)`, by EM from uniform weights. Concave in
/// `w`, so EM's fixed point is the maximum.
pub fn stacking_weights(log_densities: &[Vec<f64>]) -> Vec<f64> {
    let k = log_densities.len();
    let n = log_densities.first().map_or(0, Vec::len);
    // Densities scaled per point by their largest: the EM step is invariant
    // to a per-point factor, and the loop needs no exp.
    let p: Vec<Vec<f64>> = (0..n)
        .map(|j| {
            let top = (0..k)
                .map(|i| log_densities[i][j])
                .fold(f64::NEG_INFINITY, f64::max);
            (0..k).map(|i| (log_densities[i][j] - top).exp()).collect()
        })
        .collect();
    let mut w = vec![1.0 / k as f64; k];
    for _ in 0..20_000 {
        let mut next = vec![0.0; k];
        for pj in &p {
            let total: f64 = pj.iter().zip(&w).map(|(a, b)| a * b).sum();
            if total > 0.0 {
                for i in 0..k {
                    next[i] += w[i] * pj[i] / total;
                }
            }
        }
        let sum: f64 = next.iter().sum();
        next.iter_mut().for_each(|v| *v /= sum);
        let change = next
            .iter()
            .zip(&w)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        w = next;
        if change < 1e-12 {
            break;
        }
    }
    w
}

/// Pseudo-BMA weights: `w_i ∝ exp(elpd_i)`, elpd_i the component's CV
/// log-likelihood.
pub fn pseudo_bma_weights(elpd: &[f64]) -> Vec<f64> {
    let total = log_sum_exp(elpd);
    elpd.iter().map(|e| (e - total).exp()).collect()
}

/// One mixture component: a source conditioned at one lam.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Component {
    /// Index of its source.
    pub source: usize,
    /// Its lam.
    pub lambda: f64,
    /// Its weight in the whole mixture.
    pub weight: f64,
}

/// What a calibrated method makes of one sigma_T.
pub struct CalibratedFit {
    /// The mixture's components (a source may give several, or one of
    /// weight 0 below lam_th).
    pub components: Vec<Component>,
    /// eq. 15 at these weights.
    pub objective: f64,
}

/// The fit `method` (stacking, pseudo-BMA or marginal) makes of the CV
/// `systems`; `None` when no source reaches the threshold.
pub fn calibrated_fit(
    systems: &[ComponentCv],
    threshold: f64,
    method: LearningMethod,
) -> Option<CalibratedFit> {
    match method {
        LearningMethod::Marginal => marginal_fit(systems, threshold),
        _ => per_source_fit(systems, threshold, method),
    }
}

/// lam_i per source by its own CV log-likelihood, then weights by `method`
/// (stacking or pseudo-BMA) over the sources at or above `threshold`.
/// `None` when no source reaches the threshold.
fn per_source_fit(
    systems: &[ComponentCv],
    threshold: f64,
    method: LearningMethod,
) -> Option<CalibratedFit> {
    let mut lambdas = Vec::with_capacity(systems.len());
    let mut elpd = Vec::with_capacity(systems.len());
    for system in systems {
        let (lambda, value) = maximize_bounded(|l| system.log_densities(l).iter().sum(), -1.0, 1.0);
        lambdas.push(lambda);
        elpd.push(value);
    }
    let eligible: Vec<usize> = (0..systems.len())
        .filter(|&i| lambdas[i] >= threshold && elpd[i].is_finite())
        .collect();
    if eligible.is_empty() {
        return None;
    }
    let densities: Vec<Vec<f64>> = eligible
        .iter()
        .map(|&i| systems[i].log_densities(lambdas[i]))
        .collect();
    let sub = match method {
        LearningMethod::PseudoBma => {
            pseudo_bma_weights(&eligible.iter().map(|&i| elpd[i]).collect::<Vec<_>>())
        }
        _ => stacking_weights(&densities),
    };
    let objective = weighted_objective(&sub, &densities);
    let mut weights = vec![0.0; systems.len()];
    for (&i, &w) in eligible.iter().zip(&sub) {
        weights[i] = w;
    }
    Some(CalibratedFit {
        components: lambdas
            .iter()
            .zip(&weights)
            .enumerate()
            .map(|(source, (&lambda, &weight))| Component {
                source,
                lambda,
                weight,
            })
            .collect(),
        objective,
    })
}

/// Points of the lam quadrature of `marginal`.
pub const MARGINAL_POINTS: usize = 5;
/// Components lighter than this are dropped (and the rest renormalised):
/// they change no prediction and cost a solve each.
const NEGLIGIBLE: f64 = 1e-9;

/// lam marginalised per source over `MARGINAL_POINTS` values on
/// [max(lam_th, -1), 1] (uniform prior, CV likelihood), sources weighted
/// by pseudo-BMA on their marginal CV likelihood. `None` when no source
/// has a finite likelihood.
fn marginal_fit(systems: &[ComponentCv], threshold: f64) -> Option<CalibratedFit> {
    let lo = threshold.max(-1.0);
    let grid: Vec<f64> = if lo >= 1.0 {
        vec![1.0]
    } else {
        (0..MARGINAL_POINTS)
            .map(|q| lo + (1.0 - lo) * q as f64 / (MARGINAL_POINTS - 1) as f64)
            .collect()
    };
    let mut components = Vec::new();
    let mut densities = Vec::new();
    let mut evidence = Vec::new();
    for (i, system) in systems.iter().enumerate() {
        let per_lambda: Vec<Vec<f64>> = grid.iter().map(|&l| system.log_densities(l)).collect();
        let likelihood: Vec<f64> = per_lambda.iter().map(|d| d.iter().sum()).collect();
        let total = log_sum_exp(&likelihood);
        if !total.is_finite() {
            continue;
        }
        evidence.push(total - (grid.len() as f64).ln());
        for (q, d) in per_lambda.into_iter().enumerate() {
            components.push((
                evidence.len() - 1,
                i,
                grid[q],
                (likelihood[q] - total).exp(),
            ));
            densities.push(d);
        }
    }
    if evidence.is_empty() {
        return None;
    }
    let source_weights = pseudo_bma_weights(&evidence);
    let mut weights: Vec<f64> = components
        .iter()
        .map(|&(k, _, _, within)| source_weights[k] * within)
        .collect();
    weights.iter_mut().for_each(|w| {
        if *w < NEGLIGIBLE {
            *w = 0.0;
        }
    });
    let total: f64 = weights.iter().sum();
    weights.iter_mut().for_each(|w| *w /= total);
    let objective = weighted_objective(&weights, &densities);
    Some(CalibratedFit {
        components: components
            .iter()
            .zip(&weights)
            .filter(|(_, w)| **w > 0.0)
            .map(|(&(_, source, lambda, _), &weight)| Component {
                source,
                lambda,
                weight,
            })
            .collect(),
        objective,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_search_finds_interior_and_end_maxima() {
        let (x, v) = maximize_bounded(|x| -(x - 0.3137).powi(2), -1.0, 1.0);
        assert!((x - 0.3137).abs() < 1e-4 && v <= 0.0, "{x}");
        let (x, _) = maximize_bounded(|x| x, -1.0, 1.0);
        assert_eq!(x, 1.0, "the upper end is reachable");
    }

    #[test]
    fn stacking_weights_maximise_the_mixture_log_score() {
        // Two components, each best on half of the points: a closed form.
        // With p = (a, b) on points 1-2 and (b, a) on 3-4, the optimum is
        // w = (1/2, 1/2) by symmetry; an unbalanced case checks against a
        // fine scan of w.
        let ld = vec![vec![0.0, 0.0, -3.0, -3.0], vec![-3.0, -3.0, 0.0, 0.0]];
        let w = stacking_weights(&ld);
        assert!((w[0] - 0.5).abs() < 1e-9, "{w:?}");
        let ld = vec![
            vec![0.0, -0.5, -4.0, 0.2, -1.0],
            vec![-2.0, -0.1, 0.0, -3.0, -0.2],
        ];
        let w = stacking_weights(&ld);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let best = (0..=10_000)
            .map(|i| i as f64 / 10_000.0)
            .map(|a| (a, weighted_objective(&[a, 1.0 - a], &ld)))
            .fold(
                (0.0, f64::NEG_INFINITY),
                |b, c| if c.1 > b.1 { c } else { b },
            );
        assert!((w[0] - best.0).abs() < 2e-4, "{w:?} vs scan {best:?}");
        assert!(weighted_objective(&w, &ld) >= best.1 - 1e-9);
    }

    #[test]
    fn pseudo_bma_weights_follow_the_elpd_differences() {
        let w = pseudo_bma_weights(&[-10.0, -10.0 - 2f64.ln()]);
        assert!((w[0] - 2.0 / 3.0).abs() < 1e-12 && (w[1] - 1.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn names_round_trip() {
        for m in LearningMethod::ALL {
            assert_eq!(LearningMethod::parse(m.name()), Some(m));
            let json = serde_json::to_string(&m).unwrap();
            assert_eq!(json, format!("\"{}\"", m.name()));
        }
        assert_eq!(LearningMethod::parse("bayes"), None);
    }
}

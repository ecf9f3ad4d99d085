//! Learning methods beyond the paper's random search, on the same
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
//! - `marginal` and `marginal_open`: lam marginalised over a quadrature
//!   (method.md §10, §10.1).
//!
//! The lam_th guard applies to all but `marginal_open`: a source whose
//! lam_i is below it has weight 0.

use serde::{Deserialize, Serialize};

use crate::gp::noise_growth::GrownNoiseWeight;
use crate::mixture::gaussian_mixture::log_sum_exp;
use crate::transfer::cv::ComponentCv;

/// Which learning method made a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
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
    /// As `marginal`, with lam over [0, 1]: no source need be similar, and
    /// a source's low-lam components (down to lam = 0, the target data
    /// alone under the source's prior) carry the weight their CV
    /// likelihood gives them; lam_th only splits the weight reported as
    /// similar from the rest.
    MarginalOpen,
}

impl LearningMethod {
    /// Every method, the paper's first.
    pub const ALL: [Self; 6] = [
        Self::Paper,
        Self::Refined,
        Self::Stacking,
        Self::PseudoBma,
        Self::Marginal,
        Self::MarginalOpen,
    ];

    /// The name used in files, flags and APIs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Refined => "refined",
            Self::Stacking => "stacking",
            Self::PseudoBma => "pseudo_bma",
            Self::Marginal => "marginal",
            Self::MarginalOpen => "marginal_open",
        }
    }

    /// Parses a name.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }

    /// The weight its models put on target noise that grows beyond the
    /// target's samples (method.md §10.2): `marginal_open`'s even odds;
    /// the others keep the paper's homoscedastic target.
    pub fn grown_noise_weight(self) -> GrownNoiseWeight {
        match self {
            Self::MarginalOpen => GrownNoiseWeight::EVEN,
            _ => GrownNoiseWeight::NONE,
        }
    }
}

/// The method `travd learn` and new missions use unless told otherwise,
/// chosen by the leave-one-surface-out protocol (docs/evaluation.md, "Calibrated
/// transfer"): `marginal_open` beat the paper's LOGLIK on 8 of 9 slip
/// targets, as `marginal` did, its slip intervals cover 96.4% of the
/// test points against `marginal`'s 87.7% (bedrock's all, against 47%),
/// and its high-slip recall is nowhere below the paper's.
pub const RECOMMENDED: LearningMethod = LearningMethod::MarginalOpen;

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
    let polished = golden_section(
        f,
        (best.0 - step).max(lo),
        (best.0 + step).min(hi),
        TOLERANCE,
    );
    if polished.1 > best.1 {
        best = polished;
    }
    best
}

/// Golden-section search for a maximum of `f` on `[a, b]`, narrowed to a
/// bracket `tolerance` wide: the better of the bracket's two inner points
/// and its value (the first on a tie).
fn golden_section(
    mut f: impl FnMut(f64) -> f64,
    mut a: f64,
    mut b: f64,
    tolerance: f64,
) -> (f64, f64) {
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    let mut c = b - ratio * (b - a);
    let mut d = a + ratio * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    while b - a > tolerance {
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
    if fd > fc { (d, fd) } else { (c, fc) }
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
        LearningMethod::Marginal => marginal_fit(systems, &guarded_quadrature(threshold)),
        LearningMethod::MarginalOpen => marginal_fit(systems, &open_quadrature(threshold)),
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
/// Prior probability of `marginal_open` that a source is not similar (its
/// lam below lam_th), chosen by leave one surface out on the demo library
/// (docs/evaluation.md, "How the default was chosen"): 0.10 left rough_sand's slip
/// covered at 0.796, 0.20 lost a LOGLIK win over the paper.
pub const DISSIMILAR_PRIOR: f64 = 0.15;
/// The lam nodes below lam_th of `marginal_open`: lam = 0 alone, the target
/// data under the source's prior. Adding 0.2, 0.4 and 0.6 (or 0.4) moved
/// slip coverage by under 1% and cost a component each per source.
pub const DISSIMILAR_LAMBDAS: [f64; 1] = [0.0];

/// A lam quadrature: nodes and their prior probabilities (summing to 1).
struct Quadrature {
    lambdas: Vec<f64>,
    log_prior: Vec<f64>,
}

/// `points` equally spaced values from `lo` to `hi`, both ends included.
fn equally_spaced(lo: f64, hi: f64, points: usize) -> Vec<f64> {
    if lo >= hi || points < 2 {
        return vec![hi];
    }
    (0..points)
        .map(|q| lo + (hi - lo) * q as f64 / (points - 1) as f64)
        .collect()
}

/// `marginal`'s quadrature: a uniform prior on [max(lam_th, -1), 1].
fn guarded_quadrature(threshold: f64) -> Quadrature {
    let lambdas = equally_spaced(threshold.max(-1.0), 1.0, MARGINAL_POINTS);
    let log_prior = vec![-(lambdas.len() as f64).ln(); lambdas.len()];
    Quadrature { lambdas, log_prior }
}

/// `marginal_open`'s quadrature (method.md §10.1): `marginal`'s nodes on
/// [lam_th, 1] hold 1 - [`DISSIMILAR_PRIOR`] of the prior, uniformly; the
/// nodes of [`DISSIMILAR_LAMBDAS`] below lam_th hold the rest.
fn open_quadrature(threshold: f64) -> Quadrature {
    let guarded = guarded_quadrature(threshold);
    let low: Vec<f64> = DISSIMILAR_LAMBDAS
        .into_iter()
        .filter(|&l| l < threshold)
        .collect();
    if low.is_empty() {
        return guarded;
    }
    let similar = guarded.lambdas;
    let mut log_prior = vec![(DISSIMILAR_PRIOR / low.len() as f64).ln(); low.len()];
    log_prior.extend(vec![
        ((1.0 - DISSIMILAR_PRIOR) / similar.len() as f64).ln();
        similar.len()
    ]);
    let mut lambdas = low;
    lambdas.extend(similar);
    Quadrature { lambdas, log_prior }
}

/// Components lighter than this are dropped (and the rest renormalised):
/// they change no prediction and cost a solve each.
const NEGLIGIBLE: f64 = 1e-9;

/// lam marginalised per source over `quadrature` (its prior times the CV
/// likelihood), sources weighted by pseudo-BMA on their marginal CV
/// likelihood. `None` when no source has a finite likelihood.
fn marginal_fit(systems: &[ComponentCv], quadrature: &Quadrature) -> Option<CalibratedFit> {
    let grid = &quadrature.lambdas;
    let mut components = Vec::new();
    let mut densities = Vec::new();
    let mut evidence = Vec::new();
    for (i, system) in systems.iter().enumerate() {
        let per_lambda: Vec<Vec<f64>> = grid.iter().map(|&l| system.log_densities(l)).collect();
        // log prior + log CV likelihood per node.
        let likelihood: Vec<f64> = per_lambda
            .iter()
            .zip(&quadrature.log_prior)
            .map(|(d, p)| p + d.iter().sum::<f64>())
            .collect();
        let total = log_sum_exp(&likelihood);
        if !total.is_finite() {
            continue;
        }
        evidence.push(total);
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
    fn the_open_quadrature_gives_lam_0_the_dissimilar_prior() {
        let q = open_quadrature(0.8);
        let expected = [0.0, 0.8, 0.85, 0.9, 0.95, 1.0];
        assert_eq!(q.lambdas.len(), expected.len());
        for (got, want) in q.lambdas.iter().zip(expected) {
            assert!((got - want).abs() < 1e-15, "{:?}", q.lambdas);
        }
        let prior: Vec<f64> = q.log_prior.iter().map(|p| p.exp()).collect();
        assert!((prior.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        assert!((prior[0] - DISSIMILAR_PRIOR).abs() < 1e-15);
        assert!(prior[1..].iter().all(|p| (p - 0.85 / 5.0).abs() < 1e-15));
        // lam_th at or below 0: nothing is "dissimilar", the guarded grid.
        let q = open_quadrature(0.0);
        assert_eq!(q.lambdas, guarded_quadrature(0.0).lambdas);
        assert_eq!(q.lambdas, [0.0, 0.25, 0.5, 0.75, 1.0]);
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

//! Learning the MS-TGPR parameters (method.md §5, eq. 15): lambda per source
//! by seeded random search, sigma_T by grid search, both scored by the
//! k-fold cross-validated log-likelihood of the target outputs under the
//! mixture. Source hyperparameters are the reference GPRs', unchanged.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::base::data::Dataset;
use crate::base::error::{EngineError, Result};
use crate::base::parallel::parallel_map;
use crate::base::rng::SeededRng;
use crate::gp::exact::GpModel;
use crate::learning::calibrated::{
    CalibratedFit, LearningMethod, calibrated_fit, maximize_bounded,
};
use crate::learning::sigma_search::{best_sigma, grid_step, sigma_around};
use crate::mixture::gaussian_mixture::log_sum_exp;
use crate::mixture::mstgpr::{MsTgpr, softmax_weights};
use crate::transfer::basis_form::TargetPoints;
use crate::transfer::cv::ComponentCv;
#[cfg(any(test, feature = "testing"))]
use crate::transfer::direct::log_densities_direct;
use crate::transfer::folds::effective_folds;
use crate::transfer::low_rank_cv::{EXACT_CV_LIMIT, TargetBasis};
use crate::transfer::prior::TransferPrior;

/// A source domain's reference model, by name.
#[derive(Debug, Clone)]
pub struct SourceModel {
    /// Domain name.
    pub name: String,
    /// Its reference GPR, shared by every mission.
    pub model: Arc<GpModel>,
}

/// How the CV densities are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CvPath {
    /// §8's exact fast path (the default).
    Fast,
    /// The block matrix for every candidate: benchmarks and tests only.
    #[cfg(any(test, feature = "testing"))]
    Direct,
}

/// The sigma_T candidates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SigmaGrid {
    /// `points` values log-spaced from a quarter of the smallest source
    /// noise sd to four times the largest (or the target outputs' sd if
    /// larger): target noise is expected to be of the sources' order.
    Auto {
        /// Number of grid values.
        points: usize,
    },
    /// Explicit values (physical units).
    Values(Vec<f64>),
}

/// Search settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearningOptions {
    /// lam_th of eq. 14.
    pub lambda_threshold: f64,
    /// k of the k-fold CV.
    pub folds: usize,
    /// Random lambda vectors tried.
    pub lambda_candidates: usize,
    /// sigma_T grid.
    pub sigma_grid: SigmaGrid,
    /// Seed of the random search.
    pub seed: u64,
    /// Worker threads (results do not depend on it).
    pub threads: usize,
    /// Fast or direct CV densities (the paper's method only; the others
    /// always take the fast path).
    pub path: CvPath,
    /// How lambda, sigma_T and the weights are chosen.
    #[serde(default)]
    pub method: LearningMethod,
    /// Where a retrain of a growing target starts its sigma_T search (see
    /// [`WarmStart`]); `None` searches the whole grid.
    #[serde(default)]
    pub warm_start: Option<WarmStart>,
}

/// A retrain's start: the sigma_T its target's last model learned. Under
/// the calibrated methods, a target of more than [`EXACT_CV_LIMIT`] samples
/// that has not doubled since its last search over the whole grid searches
/// sigma_T only around this value, one grid step either side, and goes back
/// to the whole grid when the optimum has left that bracket (method.md
/// §8.5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WarmStart {
    /// The last model's sigma_T (physical).
    pub sigma_t: f64,
    /// Target samples of the last search over the whole grid.
    pub full_search_samples: usize,
}

impl Default for LearningOptions {
    fn default() -> Self {
        Self {
            lambda_threshold: 0.8,
            folds: 5,
            lambda_candidates: 200,
            sigma_grid: SigmaGrid::Auto { points: 12 },
            seed: 0,
            threads: crate::base::parallel::default_threads(),
            path: CvPath::Fast,
            method: LearningMethod::Paper,
            warm_start: None,
        }
    }
}

/// What the search found.
#[derive(Debug, Clone)]
pub struct LearningResult {
    /// The conditioned model.
    pub model: MsTgpr,
    /// Learned lambda per mixture component: per source in the order given,
    /// except under `marginal`, whose components are (source, lambda) pairs
    /// (see `model.sources()`).
    pub lambdas: Vec<f64>,
    /// Learned target noise sd (physical).
    pub sigma_t: f64,
    /// CV log-likelihood reached (eq. 15).
    pub objective: f64,
    /// Seed used.
    pub seed: u64,
    /// Random lambda vectors tried.
    pub lambda_candidates: usize,
    /// sigma_T values tried.
    pub sigma_grid: Vec<f64>,
    /// Folds used.
    pub folds: usize,
    /// The method that chose them.
    pub method: LearningMethod,
    /// Target samples of the last search over the whole sigma_T grid: this
    /// one's own when it searched the grid, its warm start's when it only
    /// searched around it.
    pub full_search_samples: usize,
}

/// The seeded lambda candidates: `count` vectors, uniform on [-1, 1]^N.
pub fn lambda_candidates(count: usize, sources: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SeededRng::new(seed);
    (0..count)
        .map(|_| (0..sources).map(|_| rng.uniform_in(-1.0, 1.0)).collect())
        .collect()
}

/// The sigma_T grid actually searched.
pub fn sigma_values(
    grid: &SigmaGrid,
    sources: &[SourceModel],
    target: &Dataset,
) -> Result<Vec<f64>> {
    match grid {
        SigmaGrid::Values(v) => {
            if v.is_empty() || v.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                return Err(EngineError::InvalidParameter {
                    name: "sigma_grid",
                    reason: format!("values must be positive and finite, got {v:?}"),
                });
            }
            Ok(v.clone())
        }
        SigmaGrid::Auto { points } => {
            if *points == 0 {
                return Err(EngineError::InvalidParameter {
                    name: "sigma_grid",
                    reason: "needs at least one point".into(),
                });
            }
            let noise_sd: Vec<f64> = sources
                .iter()
                .map(|s| s.model.noise_variance().sqrt() * s.model.normalization().std)
                .collect();
            let y = target.y();
            let mean = y.iter().sum::<f64>() / y.len() as f64;
            let target_sd =
                (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / y.len() as f64).sqrt();
            let lo = 0.25 * noise_sd.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = (4.0 * noise_sd.iter().copied().fold(0.0, f64::max))
                .max(target_sd)
                .max(lo * 1.0001);
            if *points == 1 {
                return Ok(vec![(lo * hi).sqrt()]);
            }
            Ok((0..*points)
                .map(|i| (lo.ln() + (hi / lo).ln() * i as f64 / (*points - 1) as f64).exp())
                .collect())
        }
    }
}

/// eq. 15 for one candidate: `sum_j log sum_i w_i p_i(y_j)`, where
/// `densities(i)` gives component i's CV log densities. -inf when no
/// source reaches the threshold.
fn mixture_objective(
    lambdas: &[f64],
    threshold: f64,
    mut densities: impl FnMut(usize, f64) -> Result<Vec<f64>>,
) -> Result<f64> {
    let Ok(weights) = softmax_weights(lambdas, threshold) else {
        return Ok(f64::NEG_INFINITY);
    };
    let mut per_component: Vec<(f64, Vec<f64>)> = Vec::new();
    for (i, &w) in weights.iter().enumerate() {
        if w > 0.0 {
            per_component.push((w.ln(), densities(i, lambdas[i])?));
        }
    }
    let n = per_component[0].1.len();
    Ok((0..n)
        .map(|j| {
            let terms: Vec<f64> = per_component.iter().map(|(lw, ld)| lw + ld[j]).collect();
            log_sum_exp(&terms)
        })
        .sum())
}

/// Learns lambda per source and sigma_T for `target` (physical units) and
/// returns the conditioned model with a record of the search.
pub fn learn(
    sources: &[SourceModel],
    target: &Dataset,
    options: &LearningOptions,
) -> Result<LearningResult> {
    if sources.is_empty() {
        return Err(EngineError::Empty {
            what: "source list",
        });
    }
    for s in sources {
        if s.model.dim() != target.dim() {
            return Err(EngineError::DimensionMismatch {
                what: "source feature vector",
                expected: target.dim(),
                got: s.model.dim(),
            });
        }
    }
    if options.lambda_threshold > 1.0 {
        return Err(EngineError::NoSourceAboveThreshold {
            threshold: options.lambda_threshold,
            best_lambda: 1.0,
        });
    }
    if options.lambda_candidates == 0 {
        return Err(EngineError::InvalidParameter {
            name: "lambda_candidates",
            reason: "need at least one".into(),
        });
    }
    let folds = effective_folds(target.len(), options.folds)?;
    let sigmas = sigma_values(&options.sigma_grid, sources, target)?;
    // Per source, once per target set: mu0, V_T, G (§8), or the basis
    // over points chosen once (§8.4).
    let points = TargetPoints::of(target.x());
    let priors: Vec<TransferPrior> = parallel_map(sources.iter().collect(), options.threads, |s| {
        TransferPrior::with_points(s.model.clone(), target.x(), &points)
    })
    .into_iter()
    .collect::<Result<_>>()?;
    // Above the limit, every CV runs over a target basis (§8.3).
    let bases = if target.len() > EXACT_CV_LIMIT {
        let built = parallel_map(priors.iter().collect(), options.threads, |p| {
            TargetBasis::new(p, &points, target.y(), folds).map(Arc::new)
        });
        Some(built.into_iter().collect::<Result<Vec<_>>>()?)
    } else {
        None
    };
    let search = Search {
        priors: &priors,
        bases: bases.as_deref(),
        names: sources.iter().map(|s| s.name.clone()).collect(),
        y_t: target.y(),
        sigmas,
        folds,
        options,
    };
    let ((model, lambdas, sigma_t, objective), full_search_samples) = match options.method {
        LearningMethod::Paper | LearningMethod::Refined => (search.paper()?, target.len()),
        LearningMethod::Stacking
        | LearningMethod::PseudoBma
        | LearningMethod::Marginal
        | LearningMethod::MarginalOpen => search.calibrated()?,
    };
    Ok(LearningResult {
        model,
        lambdas,
        sigma_t,
        objective,
        seed: options.seed,
        lambda_candidates: options.lambda_candidates,
        sigma_grid: search.sigmas,
        folds,
        method: options.method,
        full_search_samples,
    })
}

/// What one search works on: the sources' priors over the target inputs,
/// the target outputs, the sigma_T grid and the CV folds.
struct Search<'a> {
    priors: &'a [TransferPrior],
    bases: Option<&'a [Arc<TargetBasis>]>,
    names: Vec<String>,
    y_t: &'a [f64],
    sigmas: Vec<f64>,
    folds: usize,
    options: &'a LearningOptions,
}

/// A learned mixture with its lambdas, sigma_T and objective.
type Learned = (MsTgpr, Vec<f64>, f64, f64);

impl Search<'_> {
    fn no_source(&self, best_lambda: f64) -> EngineError {
        EngineError::NoSourceAboveThreshold {
            threshold: self.options.lambda_threshold,
            best_lambda,
        }
    }

    /// The paper's search (method.md §4): random lambda candidates, the
    /// sigma_T grid, softmax weights; `refined` polishes the best.
    fn paper(&self) -> Result<Learned> {
        let options = self.options;
        let threshold = options.lambda_threshold;
        let candidates =
            lambda_candidates(options.lambda_candidates, self.priors.len(), options.seed);
        let best = random_search(
            self.priors,
            self.bases,
            self.y_t,
            &self.sigmas,
            &candidates,
            self.folds,
            options,
        )?;
        let (mut objective, si, ci) = best.ok_or_else(|| {
            self.no_source(
                candidates
                    .iter()
                    .flatten()
                    .copied()
                    .fold(f64::NEG_INFINITY, f64::max),
            )
        })?;
        let mut lambdas = candidates[ci].clone();
        let mut sigma_t = self.sigmas[si];
        if options.method == LearningMethod::Refined {
            (lambdas, sigma_t, objective) = refine(
                self.priors,
                self.bases,
                self.y_t,
                &self.sigmas,
                self.folds,
                threshold,
                lambdas,
                sigma_t,
                objective,
            )?;
        }
        let model = MsTgpr::with_softmax(
            self.priors,
            &self.names,
            &lambdas,
            threshold,
            sigma_t,
            self.y_t,
        )?;
        Ok((model, lambdas, sigma_t, objective))
    }

    /// The warm start's sigma_T when this search may start from it (see
    /// [`WarmStart`]).
    fn local_start(&self) -> Option<WarmStart> {
        let n = self.y_t.len();
        self.options.warm_start.filter(|w| {
            w.sigma_t.is_finite()
                && w.sigma_t > 0.0
                && n > EXACT_CV_LIMIT
                && w.full_search_samples > 0
                && n < 2 * w.full_search_samples
        })
    }

    /// The calibrated methods (method.md §7): per sigma_T the CV systems,
    /// then stacking, pseudo-BMA or the lambda marginal; with the target
    /// samples of the last search over the whole grid.
    fn calibrated(&self) -> Result<(Learned, usize)> {
        let options = self.options;
        let fit_at = |sigma: f64| -> Result<Option<CalibratedFit>> {
            let systems = cv_systems(self.priors, self.bases, self.y_t, sigma, self.folds)?;
            Ok(calibrated_fit(
                &systems,
                options.lambda_threshold,
                options.method,
            ))
        };
        let objective_at = |sigma: f64| match fit_at(sigma) {
            Ok(fit) => fit.map_or(f64::NEG_INFINITY, |f| f.objective),
            // Reported below if no sigma_T works at all.
            Err(_) => f64::NEG_INFINITY,
        };
        let local = self.local_start().and_then(|w| {
            let step = grid_step(&self.sigmas)?;
            let sigma = sigma_around(w.sigma_t, step, options.threads, &objective_at)?;
            Some((sigma, w.full_search_samples))
        });
        let full = || best_sigma(&self.sigmas, options.threads, objective_at);
        let (sigma_t, full_search_samples) = match local.or_else(|| Some((full()?, self.y_t.len())))
        {
            Some(found) => found,
            // Say what failed: a numerical error at every sigma_T is not
            // "no similar source".
            None => {
                if let Some(&first) = self.sigmas.first() {
                    fit_at(first)?;
                }
                return Err(self.no_source(f64::NEG_INFINITY));
            }
        };
        let fit = fit_at(sigma_t)?.ok_or_else(|| self.no_source(f64::NEG_INFINITY))?;
        // One prior per component: under `marginal` the same source is
        // conditioned at each lam of the quadrature.
        let component_priors: Vec<TransferPrior> = fit
            .components
            .iter()
            .map(|c| self.priors[c.source].clone())
            .collect();
        let component_names: Vec<String> = fit
            .components
            .iter()
            .map(|c| self.names[c.source].clone())
            .collect();
        let lambdas: Vec<f64> = fit.components.iter().map(|c| c.lambda).collect();
        let weights: Vec<f64> = fit.components.iter().map(|c| c.weight).collect();
        let model = MsTgpr::with_weights(
            &component_priors,
            &component_names,
            &lambdas,
            &weights,
            sigma_t,
            self.y_t,
        )?
        .with_grown_noise(options.method.grown_noise_weight())?;
        Ok((
            (model, lambdas, sigma_t, fit.objective),
            full_search_samples,
        ))
    }
}

/// Every source's CV system at `sigma` (§8: one eigendecomposition per
/// source and fold, after which each lambda costs O(n_R n_H); over a
/// target basis, §8.3, an m x m one and O(n_H m)).
fn cv_systems(
    priors: &[TransferPrior],
    bases: Option<&[Arc<TargetBasis>]>,
    y_t: &[f64],
    sigma: f64,
    folds: usize,
) -> Result<Vec<ComponentCv>> {
    match bases {
        Some(bases) => priors
            .iter()
            .zip(bases)
            .map(|(p, b)| ComponentCv::over_basis(p, b, y_t, sigma))
            .collect(),
        None => priors
            .iter()
            .map(|p| ComponentCv::new(p, y_t, sigma, folds))
            .collect(),
    }
}

/// The paper's search: every lambda candidate at every sigma_T; the best
/// (objective, sigma index, candidate index), ties to the earliest.
fn random_search(
    priors: &[TransferPrior],
    bases: Option<&[Arc<TargetBasis>]>,
    y_t: &[f64],
    sigmas: &[f64],
    candidates: &[Vec<f64>],
    folds: usize,
    options: &LearningOptions,
) -> Result<Option<(f64, usize, usize)>> {
    let threshold = options.lambda_threshold;
    let per_sigma = parallel_map(
        sigmas.iter().copied().enumerate().collect(),
        options.threads,
        |(si, sigma)| {
            let mut best: Option<(f64, usize)> = None;
            let mut consider = |objective: f64, ci: usize| {
                if objective.is_finite() && best.is_none_or(|(b, _)| objective > b) {
                    best = Some((objective, ci));
                }
            };
            match options.path {
                CvPath::Fast => {
                    let systems = cv_systems(priors, bases, y_t, sigma, folds)?;
                    for (ci, lams) in candidates.iter().enumerate() {
                        let obj = mixture_objective(lams, threshold, |i, l| {
                            Ok(systems[i].log_densities(l))
                        })?;
                        consider(obj, ci);
                    }
                }
                #[cfg(any(test, feature = "testing"))]
                CvPath::Direct => {
                    for (ci, lams) in candidates.iter().enumerate() {
                        let obj = mixture_objective(lams, threshold, |i, l| {
                            log_densities_direct(&priors[i], y_t, sigma, folds, l)
                        })?;
                        consider(obj, ci);
                    }
                }
            }
            Ok::<_, EngineError>(best.map(|(obj, ci)| (obj, si, ci)))
        },
    );
    let mut best: Option<(f64, usize, usize)> = None;
    for outcome in per_sigma {
        if let Some((obj, si, ci)) = outcome?
            && best.is_none_or(|(b, bs, bc)| obj > b || (obj == b && (si, ci) < (bs, bc)))
        {
            best = Some((obj, si, ci));
        }
    }
    Ok(best)
}

/// Coordinate ascent on eq. 15 from the random search's optimum: a bounded
/// 1-D search per lam_i, then over log sigma_T within the grid's range,
/// until a sweep gains less than 1e-6 nats. Never ends below its start.
#[allow(clippy::too_many_arguments)]
fn refine(
    priors: &[TransferPrior],
    bases: Option<&[Arc<TargetBasis>]>,
    y_t: &[f64],
    sigmas: &[f64],
    folds: usize,
    threshold: f64,
    mut lambdas: Vec<f64>,
    mut sigma_t: f64,
    mut objective: f64,
) -> Result<(Vec<f64>, f64, f64)> {
    let build = |sigma: f64| cv_systems(priors, bases, y_t, sigma, folds);
    let eval = |systems: &[ComponentCv], lams: &[f64]| {
        mixture_objective(lams, threshold, |i, l| Ok(systems[i].log_densities(l)))
            .unwrap_or(f64::NEG_INFINITY)
    };
    let (lo, hi) = sigmas
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &s| (a.min(s), b.max(s)));
    let mut systems = build(sigma_t)?;
    for _sweep in 0..4 {
        let start = objective;
        for i in 0..lambdas.len() {
            let mut trial = lambdas.clone();
            let (l, v) = maximize_bounded(
                |l| {
                    trial[i] = l;
                    eval(&systems, &trial)
                },
                -1.0,
                1.0,
            );
            if v > objective {
                lambdas[i] = l;
                objective = v;
            }
        }
        let (log_sigma, v) = maximize_bounded(
            |ls| build(ls.exp()).map_or(f64::NEG_INFINITY, |s| eval(&s, &lambdas)),
            lo.ln(),
            hi.ln(),
        );
        if v > objective {
            sigma_t = log_sigma.exp();
            systems = build(sigma_t)?;
            objective = v;
        }
        if objective - start < 1e-6 {
            break;
        }
    }
    Ok((lambdas, sigma_t, objective))
}

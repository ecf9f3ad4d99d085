//! Ranking candidates and picking a batch (method.md §14.3): each pick is
//! the best-scoring candidate, after which the model is conditioned on a
//! fantasised observation there, so the next pick is scored by what the
//! earlier ones leave to learn. One fantasy at the predictive mean would
//! leave a bimodal mixture's weights where they were (the mean lies
//! between the modes, equally likely under both); instead the first pick
//! splits the model into [`WORLDS`] fantasies, one per stratum of the
//! observation's predictive distribution, each conditioned on that
//! stratum's median from then on, and a later candidate's score is its
//! mean over them.

use faer::{Mat, MatRef};

use crate::advice::information::PointMixture;
use crate::base::error::{EngineError, Result};
use crate::base::support::PointSupport;
use crate::mixture::gaussian_mixture::Mixture;
use crate::mixture::joint_mixture::JointMixture;
use crate::mixture::mstgpr::MsTgpr;
use crate::mixture::risk::p_risk;

/// Fantasies a batch is scored over after its first pick.
pub const WORLDS: usize = 8;

/// One pick: which candidate and what its score is made of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Suggestion {
    /// Row of the candidate in the joint predictive.
    pub candidate: usize,
    /// `information + variance_reduction`.
    pub score: f64,
    /// The weight term: nats an observation there carries about which
    /// mixture component holds (method.md §14.1).
    pub information: f64,
    /// The variance term: the mean share of the latent predictive
    /// variance at the inputs of interest an observation there removes
    /// within the components (method.md §14.2).
    pub variance_reduction: f64,
}

/// What [`advise`] answers: the picks, and each candidate's own risk and
/// support.
#[derive(Debug, Clone)]
pub struct SafeAdvice {
    /// Best first.
    pub picks: Vec<Suggestion>,
    /// Each candidate's P(y >= y_threshold) for an observation (eq. 17).
    pub p_risk: Vec<f64>,
    /// Where each candidate stands on the model's data (method.md §12).
    pub support: Vec<PointSupport>,
}

/// Up to `count` of the first `candidates` rows of `x` whose own P(y >=
/// y_threshold) under `model` is at most `max_p_unsafe`, by [`suggest`] on
/// the joint predictive over every row of `x` (the rows after the
/// candidates are the inputs of interest).
pub fn advise(
    model: &MsTgpr,
    x: MatRef<'_, f64>,
    candidates: usize,
    y_threshold: f64,
    max_p_unsafe: f64,
    count: usize,
) -> Result<SafeAdvice> {
    let point = model.predict(x.subrows(0, candidates.min(x.nrows())))?;
    let p_risk: Vec<f64> = (0..point.len())
        .map(|i| p_risk(&point.observation(i), y_threshold))
        .collect();
    let safe: Vec<bool> = p_risk.iter().map(|p| *p <= max_p_unsafe).collect();
    let picks = suggest(&model.predict_joint(x)?, candidates, &safe, count)?;
    Ok(SafeAdvice {
        picks,
        p_risk,
        support: point.support,
    })
}

/// The weights and means of one fantasy; the covariances, which do not
/// depend on what was observed, are shared by all.
#[derive(Debug, Clone)]
struct World {
    weights: Vec<f64>,
    means: Vec<Vec<f64>>,
}

/// A joint predictive being conditioned on fantasised picks.
struct Fantasy {
    worlds: Vec<World>,
    covariances: Vec<Mat<f64>>,
    noise: Vec<Vec<f64>>,
    candidates: usize,
}

/// Up to `count` candidates by greedy expected information: rows
/// `0..candidates` of `joint` are the candidates, the rows after them the
/// inputs of interest; only candidates with `eligible[i]` are picked, and
/// each at most once. Fewer than `count` come back when fewer are
/// eligible.
pub fn suggest(
    joint: &JointMixture,
    candidates: usize,
    eligible: &[bool],
    count: usize,
) -> Result<Vec<Suggestion>> {
    if candidates > joint.len() || eligible.len() != candidates {
        return Err(EngineError::DimensionMismatch {
            what: "sampling candidates",
            expected: candidates.min(joint.len()),
            got: eligible.len(),
        });
    }
    let mut fantasy = Fantasy::of(joint, candidates);
    let mut open = eligible.to_vec();
    let mut picks = Vec::with_capacity(count);
    let mut scratch = Vec::new();
    while picks.len() < count {
        let spread = fantasy.interest_variances();
        let best = (0..candidates)
            .filter(|&i| open[i])
            .map(|i| fantasy.score(i, &spread, &mut scratch))
            .max_by(|a, b| a.score.total_cmp(&b.score));
        let Some(best) = best else { break };
        open[best.candidate] = false;
        picks.push(best);
        if picks.len() < count {
            fantasy.observe(best.candidate);
        }
    }
    Ok(picks)
}

impl Fantasy {
    fn of(joint: &JointMixture, candidates: usize) -> Self {
        Self {
            worlds: vec![World {
                weights: joint.weights.clone(),
                means: joint.components.iter().map(|c| c.mean.clone()).collect(),
            }],
            covariances: joint
                .components
                .iter()
                .map(|c| c.latent_covariance.clone())
                .collect(),
            noise: joint
                .components
                .iter()
                .map(|c| c.noise_variance.clone())
                .collect(),
            candidates,
        }
    }

    /// Variance of an observation at row `i` under component `k`.
    fn observed_variance(&self, k: usize, i: usize) -> f64 {
        (self.covariances[k][(i, i)].max(0.0) + self.noise[k][i]).max(f64::MIN_POSITIVE)
    }

    /// Each fantasy's latent predictive variance at each input of interest,
    /// `Var(f(x*)) = sum_k w_k (C_k(x*, x*) + (m_k(x*) - mean(x*))^2)`: the
    /// same for every candidate of a pick.
    fn interest_variances(&self) -> Vec<Vec<f64>> {
        self.worlds
            .iter()
            .map(|world| {
                let n = world.means.first().map_or(0, Vec::len);
                (self.candidates..n)
                    .map(|j| {
                        let mean: f64 = world
                            .weights
                            .iter()
                            .zip(&world.means)
                            .map(|(w, m)| w * m[j])
                            .sum();
                        world
                            .weights
                            .iter()
                            .enumerate()
                            .map(|(k, w)| {
                                let c = self.covariances[k][(j, j)].max(0.0);
                                w * (c + (world.means[k][j] - mean).powi(2))
                            })
                            .sum()
                    })
                    .collect()
            })
            .collect()
    }

    /// The candidate's terms, averaged over the fantasies; `spread` is
    /// [`Self::interest_variances`].
    fn score(&self, i: usize, spread: &[Vec<f64>], scratch: &mut Vec<f64>) -> Suggestion {
        let variances: Vec<f64> = (0..self.covariances.len())
            .map(|k| self.observed_variance(k, i))
            .collect();
        let (mut information, mut variance_reduction) = (0.0, 0.0);
        for (world, spread) in self.worlds.iter().zip(spread) {
            let means: Vec<f64> = world.means.iter().map(|m| m[i]).collect();
            information += PointMixture {
                weights: &world.weights,
                means: &means,
                variances: &variances,
            }
            .component_information(scratch);
            variance_reduction += self.variance_reduction(world, spread, i, &variances);
        }
        let n = self.worlds.len() as f64;
        let (information, variance_reduction) = (information / n, variance_reduction / n);
        Suggestion {
            candidate: i,
            score: information + variance_reduction,
            information,
            variance_reduction,
        }
    }

    /// `V(x) = mean_j [sum_k w_k C_k(x*_j, x)^2 / v_k(x)] / Var(f(x*_j))`
    /// (method.md §14.2), `v_k(x)` the variance of an observation at the
    /// candidate, `spread` the fantasy's `Var(f(x*_j))`: each term at most
    /// the component's own latent variance at `x*_j`, so `V` lies in [0, 1].
    fn variance_reduction(&self, world: &World, spread: &[f64], i: usize, observed: &[f64]) -> f64 {
        let mut total = 0.0;
        let mut counted = 0usize;
        for (j, &variance) in (self.candidates..).zip(spread) {
            if variance > 0.0 {
                let removed: f64 = world
                    .weights
                    .iter()
                    .enumerate()
                    .map(|(k, w)| w * self.covariances[k][(j, i)].powi(2) / observed[k])
                    .sum();
                total += (removed / variance).min(1.0);
                counted += 1;
            }
        }
        if counted == 0 {
            0.0
        } else {
            total / counted as f64
        }
    }

    /// Conditions the model on an observation at row `i`: the first time,
    /// one fantasy becomes [`WORLDS`], observing the medians of the
    /// predictive's equal-probability strata; afterwards each fantasy
    /// observes the quantile of its own stratum. Weights follow each
    /// component's likelihood of the value, means and covariances the
    /// Gaussian update `m += c (y - m_i) / v_i`, `C -= c c^T / v_i`, `c` the
    /// covariance with row `i`.
    fn observe(&mut self, i: usize) {
        if self.worlds.len() == 1 {
            self.worlds = vec![self.worlds[0].clone(); WORLDS];
        }
        let variances: Vec<f64> = (0..self.covariances.len())
            .map(|k| self.observed_variance(k, i))
            .collect();
        let columns: Vec<Vec<f64>> = self
            .covariances
            .iter()
            .map(|c| (0..c.nrows()).map(|a| c[(a, i)]).collect())
            .collect();
        for (r, world) in self.worlds.iter_mut().enumerate() {
            let mixture = Mixture {
                weights: world.weights.clone(),
                means: world.means.iter().map(|m| m[i]).collect(),
                variances: variances.clone(),
            };
            let y = mixture.quantile((r as f64 + 0.5) / WORLDS as f64);
            let mut log_weights = Vec::with_capacity(variances.len());
            for (k, v) in variances.iter().enumerate() {
                let residual = y - world.means[k][i];
                log_weights.push(if world.weights[k] > 0.0 {
                    world.weights[k].ln() - 0.5 * (v.ln() + residual * residual / v)
                } else {
                    f64::NEG_INFINITY
                });
                for (m, c) in world.means[k].iter_mut().zip(&columns[k]) {
                    *m += c * residual / v;
                }
            }
            let max = log_weights
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            let unnormalised: Vec<f64> = log_weights.iter().map(|l| (l - max).exp()).collect();
            let total: f64 = unnormalised.iter().sum();
            world.weights = unnormalised.iter().map(|u| u / total).collect();
        }
        for ((c, column), v) in self.covariances.iter_mut().zip(&columns).zip(&variances) {
            for (a, ca) in column.iter().enumerate() {
                for (b, cb) in column.iter().enumerate() {
                    c[(a, b)] -= ca * cb / v;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gp::joint::JointGaussian;

    /// A zero-mean GP with the squared-exponential kernel (signal variance
    /// 1, lengthscale `l`) and noise `noise` at `x`.
    fn gp(x: &[f64], l: f64, mean: impl Fn(f64) -> f64, noise: f64) -> JointGaussian {
        let n = x.len();
        let cov = Mat::from_fn(n, n, |a, b| (-(x[a] - x[b]).powi(2) / (2.0 * l * l)).exp());
        JointGaussian::new(x.iter().map(|&x| mean(x)).collect(), cov, vec![noise; n])
    }

    #[test]
    fn one_gaussian_process_gives_no_information_and_the_closed_form_variance_term() {
        // Candidates 0..=4, one input of interest at 10 (lengthscale 4):
        // V(x) = k(10, x)^2 / (k(x, x) + noise) / k(10, 10).
        let x = [0.0, 1.0, 2.0, 3.0, 4.0, 10.0];
        let joint = JointMixture::single(gp(&x, 4.0, |_| 0.2, 0.01));
        let picks = suggest(&joint, 5, &[true; 5], 1).unwrap();
        let want = (-(10.0_f64 - 4.0).powi(2) / 32.0).exp().powi(2) / 1.01;
        assert_eq!(picks[0].candidate, 4, "the candidate nearest the interest");
        assert_eq!(picks[0].information, 0.0);
        assert!(
            (picks[0].variance_reduction - want).abs() < 1e-14,
            "{picks:?} vs {want}"
        );
    }

    #[test]
    fn ineligible_candidates_are_never_picked_and_none_twice() {
        let x = [0.0, 1.0, 2.0, 3.0, 4.0, 10.0];
        let joint = JointMixture::single(gp(&x, 4.0, |_| 0.2, 0.01));
        let eligible = [true, true, false, true, false];
        let picks = suggest(&joint, 5, &eligible, 10).unwrap();
        let mut chosen: Vec<usize> = picks.iter().map(|p| p.candidate).collect();
        assert_eq!(chosen[0], 3, "the best eligible one");
        chosen.sort_unstable();
        assert_eq!(chosen, vec![0, 1, 3]);
    }

    #[test]
    fn where_two_hypotheses_part_the_information_is_and_a_pick_spreads_the_next() {
        // Two equally weighted curves that agree below 8 and part above.
        let x: Vec<f64> = (0..=12).map(f64::from).collect();
        let flat = |x: f64| 0.1 + 0.01 * x;
        let steep = |x: f64| flat(x) + 0.05 * (x - 8.0).max(0.0);
        let a = gp(&x, 3.0, flat, 1e-4);
        let b = gp(&x, 3.0, steep, 1e-4);
        let scale = |g: JointGaussian| {
            JointGaussian::new(
                g.mean,
                g.latent_covariance * faer::Scale(1e-4),
                g.noise_variance,
            )
        };
        let joint = JointMixture::new(vec![0.5, 0.5], vec![scale(a), scale(b)]).unwrap();
        let picks = suggest(&joint, 13, &[true; 13], 2).unwrap();
        assert_eq!(picks[0].candidate, 12, "{picks:?}");
        assert!(
            picks[0].information > 0.6,
            "the curves 0.2 apart, sd 0.014: told apart"
        );
        // The first pick settles which curve holds: the second one learns
        // nearly nothing more about it.
        assert!(picks[1].information < 1e-3, "{picks:?}");
    }
}

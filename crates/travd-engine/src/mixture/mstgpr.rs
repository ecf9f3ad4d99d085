//! Multi-source transfer GPR (method.md §4): a weighted mixture of one
//! transfer GPR per source, weights softmax(lambda) over the sources whose
//! lambda reaches the threshold.

use std::sync::Arc;

use faer::MatRef;

use crate::base::data::validate_queries;
use crate::base::error::{EngineError, Result};
use crate::base::parallel::{default_threads, parallel_map};
use crate::base::support::{ComponentCover, InputBox, PointSupport, point_support};
use crate::gp::noise_growth::GrownNoiseWeight;
use crate::mixture::gaussian_mixture::Mixture;
use crate::mixture::query::{ComponentTable, Predictor};
use crate::transfer::prior::{
    ComponentPrediction, TransferGpr, TransferPrior, check_lambda, check_sigma_t,
};

/// eq. 14 with the threshold: `w_i = exp(lam_i) / sum_j exp(lam_j)` over the
/// sources with `lam_j >= lam_th`; the others get 0. Refuses explicitly when
/// no source passes.
pub fn softmax_weights(lambdas: &[f64], threshold: f64) -> Result<Vec<f64>> {
    if lambdas.is_empty() {
        return Err(EngineError::Empty {
            what: "source list",
        });
    }
    for &l in lambdas {
        check_lambda(l)?;
    }
    let passing: Vec<bool> = lambdas.iter().map(|&l| l >= threshold).collect();
    if !passing.iter().any(|&p| p) {
        return Err(EngineError::NoSourceAboveThreshold {
            threshold,
            best_lambda: lambdas.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        });
    }
    let total: f64 = lambdas
        .iter()
        .zip(&passing)
        .filter(|(_, p)| **p)
        .map(|(l, _)| l.exp())
        .sum();
    Ok(lambdas
        .iter()
        .zip(&passing)
        .map(|(l, &p)| if p { l.exp() / total } else { 0.0 })
        .collect())
}

/// Query points per unit of parallel prediction work: big enough that the
/// per-block matrix products run at speed, small enough to spread.
const PREDICT_BLOCK: usize = 512;
/// Queries of fewer points than this are predicted on the calling thread.
const PARALLEL_PREDICT_POINTS: usize = 256;

/// One source's place in the model.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceWeight {
    /// Source domain name (shared: every prediction names it per component).
    pub source: Arc<str>,
    /// Learned similarity.
    pub lambda: f64,
    /// Mixture weight (0 below the threshold).
    pub weight: f64,
    /// In a prediction, whether this entry is its component under the
    /// hypothesis that the target noise grows beyond the target's samples
    /// (§10.2); the model's own list has none.
    pub grown_noise: bool,
}

/// A conditioned MS-TGPR model.
#[derive(Debug, Clone)]
pub struct MsTgpr {
    sigma_t: f64,
    sources: Vec<SourceWeight>,
    active: Vec<(usize, TransferGpr)>,
    grown_noise: GrownNoiseWeight,
    predictor: Predictor,
    /// The box of the target's inputs (§12), shared by every component.
    target_box: Option<InputBox>,
}

impl MsTgpr {
    /// Builds the model from one prior per source (all on the same target
    /// inputs), their lambdas and explicit weights (summing to 1; a zero
    /// weight drops the component).
    pub fn with_weights(
        priors: &[TransferPrior],
        names: &[String],
        lambdas: &[f64],
        weights: &[f64],
        sigma_t: f64,
        y_t: &[f64],
    ) -> Result<Self> {
        let n = priors.len();
        for (what, len) in [
            ("source names", names.len()),
            ("lambdas", lambdas.len()),
            ("weights", weights.len()),
        ] {
            if len != n {
                return Err(EngineError::DimensionMismatch {
                    what,
                    expected: n,
                    got: len,
                });
            }
        }
        check_sigma_t(sigma_t)?;
        let total: f64 = weights.iter().sum();
        if weights.iter().any(|w| !(w.is_finite() && *w >= 0.0)) || (total - 1.0).abs() > 1e-9 {
            return Err(EngineError::InvalidParameter {
                name: "weights",
                reason: format!("must be non-negative and sum to 1, got {weights:?}"),
            });
        }
        let mut active = Vec::new();
        for (i, prior) in priors.iter().enumerate() {
            check_lambda(lambdas[i])?;
            if weights[i] > 0.0 {
                active.push((i, prior.condition(lambdas[i], sigma_t, y_t)?));
            }
        }
        let sources = (0..n)
            .map(|i| SourceWeight {
                source: Arc::from(names[i].as_str()),
                lambda: lambdas[i],
                weight: weights[i],
                grown_noise: false,
            })
            .collect();
        let predictor = Predictor::new(active.iter().map(|(_, t)| t), false)?;
        let target_box = priors
            .first()
            .and_then(|p| InputBox::of_rows(p.x_t(), |_| true));
        Ok(Self {
            sigma_t,
            sources,
            active,
            grown_noise: GrownNoiseWeight::NONE,
            predictor,
            target_box,
        })
    }

    /// The same model with `weight` on the hypothesis that the target noise
    /// grows beyond the target's samples as each component's source says
    /// (§10.2): every component's weight is split between its prediction
    /// with the noise at its fitted level and with the noise grown.
    pub fn with_grown_noise(mut self, weight: GrownNoiseWeight) -> Result<Self> {
        self.predictor = Predictor::new(self.active.iter().map(|(_, t)| t), !weight.is_none())?;
        self.grown_noise = weight;
        Ok(self)
    }

    /// The weight on the grown-noise hypothesis (§10.2).
    pub fn grown_noise(&self) -> GrownNoiseWeight {
        self.grown_noise
    }

    /// Builds the model with the paper's weights, softmax(lambda) over the
    /// sources at or above `threshold` (eq. 14).
    pub fn with_softmax(
        priors: &[TransferPrior],
        names: &[String],
        lambdas: &[f64],
        threshold: f64,
        sigma_t: f64,
        y_t: &[f64],
    ) -> Result<Self> {
        let weights = softmax_weights(lambdas, threshold)?;
        Self::with_weights(priors, names, lambdas, &weights, sigma_t, y_t)
    }

    /// Target noise sd (physical).
    pub fn sigma_t(&self) -> f64 {
        self.sigma_t
    }

    /// Every source with its lambda and weight.
    pub fn sources(&self) -> &[SourceWeight] {
        &self.sources
    }

    /// The weight of the components whose lambda is below `threshold`:
    /// how much of the mixture says no source is similar (method.md §10.1).
    pub fn weight_below(&self, threshold: f64) -> f64 {
        self.sources
            .iter()
            .filter(|s| s.lambda < threshold)
            .fold(0.0, |total, s| total + s.weight)
    }

    /// The components with positive weight.
    pub fn active_components(&self) -> impl Iterator<Item = (&SourceWeight, &TransferGpr)> {
        self.active.iter().map(|(i, t)| (&self.sources[*i], t))
    }

    /// Where each row of `x` stands on the model's data (§12): a
    /// grown-noise twin splits its component's weight, so the components
    /// alone give the same supported weight.
    pub fn support(&self, x: MatRef<'_, f64>) -> Vec<PointSupport> {
        let covers: Vec<ComponentCover<'_>> = self
            .active
            .iter()
            .map(|(i, t)| ComponentCover {
                weight: self.sources[*i].weight,
                transfers: self.sources[*i].lambda > 0.0,
                source_box: t.prior().source().support(),
            })
            .collect();
        point_support(x, self.target_box.as_ref(), &covers)
    }

    /// Predictive mixture at each row of `x` (eq. 13), by the query path
    /// of method.md §8.1.
    ///
    /// A large query is split into blocks of points spread over the cores;
    /// the results do not depend on the split.
    pub fn predict(&self, x: MatRef<'_, f64>) -> Result<MixturePrediction> {
        let m = x.nrows();
        if let Some((_, first)) = self.active.first() {
            validate_queries(x, first.prior().source().dim())?;
        }
        let blocks: Vec<(usize, usize)> = (0..m.div_ceil(PREDICT_BLOCK).max(1))
            .map(|b| (b * PREDICT_BLOCK, PREDICT_BLOCK.min(m - b * PREDICT_BLOCK)))
            .collect();
        // A small query is cheaper than the threads it would start (tens of
        // microseconds each), and on a server the requests are the
        // parallelism: only a large batch fans out.
        let threads = if m < PARALLEL_PREDICT_POINTS {
            1
        } else {
            default_threads()
        };
        let pieces = parallel_map(blocks, threads, |(start, len)| {
            self.predictor.predict(x.subrows(start, len))
        });
        // Blocks come back in order; point-major tables concatenate.
        let mut table = ComponentTable::empty(self.predictor.len(), m);
        for piece in pieces {
            table.append(piece);
        }
        // In the predictor's order: each component, then (§10.2) its
        // grown-noise twin.
        let mut components: Vec<SourceWeight> = Vec::with_capacity(self.predictor.len());
        for (i, _) in &self.active {
            let source = &self.sources[*i];
            if self.grown_noise.is_none() {
                components.push(source.clone());
                continue;
            }
            let [fitted, grown] = self.grown_noise.split(source.weight);
            components.push(SourceWeight {
                weight: fitted,
                ..source.clone()
            });
            components.push(SourceWeight {
                weight: grown,
                grown_noise: true,
                ..source.clone()
            });
        }
        Ok(MixturePrediction {
            weights: components.iter().map(|s| s.weight).collect(),
            support: self.support(x),
            components,
            table,
        })
    }
}

/// The mixture at a batch of points: the active components, and each
/// one's prediction at every point.
#[derive(Debug, Clone, PartialEq)]
pub struct MixturePrediction {
    /// The active components, in order.
    pub components: Vec<SourceWeight>,
    /// Their weights, contiguous.
    weights: Vec<f64>,
    table: ComponentTable,
    /// Where each point stands on the model's data (§12).
    pub support: Vec<PointSupport>,
}

/// The components' Gaussians at one point (physical units), in component
/// order, with their weights.
#[derive(Debug, Clone, Copy)]
pub struct PointComponents<'a> {
    /// Mixture weights.
    pub weights: &'a [f64],
    /// Means.
    pub means: &'a [f64],
    /// Observation variances.
    pub variances: &'a [f64],
    /// Latent variances.
    pub latent_variances: &'a [f64],
}

impl MixturePrediction {
    /// A prediction from each component's own prediction at the same
    /// points, with the points' support.
    pub fn from_components(
        parts: Vec<(SourceWeight, ComponentPrediction)>,
        support: Vec<PointSupport>,
    ) -> Self {
        let m = parts.first().map_or(0, |(_, p)| p.mean.len());
        let k = parts.len();
        let mut table = ComponentTable::empty(k, m);
        for i in 0..m {
            for (_, p) in &parts {
                table.push(p.mean[i], p.latent_variance[i], p.variance[i]);
            }
        }
        let components: Vec<SourceWeight> = parts.into_iter().map(|(s, _)| s).collect();
        Self {
            weights: components.iter().map(|s| s.weight).collect(),
            components,
            table,
            support,
        }
    }

    /// Number of query points.
    pub fn len(&self) -> usize {
        self.table.points()
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The components at point i.
    pub fn at(&self, i: usize) -> PointComponents<'_> {
        let k = self.components.len();
        let r = i * k..(i + 1) * k;
        PointComponents {
            weights: &self.weights,
            means: &self.table.mean[r.clone()],
            variances: &self.table.variance[r.clone()],
            latent_variances: &self.table.latent_variance[r],
        }
    }

    /// Distribution of an observation y at point i.
    pub fn observation(&self, i: usize) -> Mixture {
        let p = self.at(i);
        Mixture {
            weights: p.weights.to_vec(),
            means: p.means.to_vec(),
            variances: p.variances.to_vec(),
        }
    }

    /// Distribution of the latent f at point i.
    pub fn latent(&self, i: usize) -> Mixture {
        let p = self.at(i);
        Mixture {
            weights: p.weights.to_vec(),
            means: p.means.to_vec(),
            variances: p.latent_variances.to_vec(),
        }
    }
}

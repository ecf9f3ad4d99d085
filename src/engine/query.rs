//! The query path of a conditioned MS-TGPR model (method.md §8.1):
//! everything that does not depend on the query point is made once, when
//! the model is built, and the work that depends only on a source (its
//! basis at the point, its mean, its share of the variance) is done once
//! per source, not once per lambda component.

use std::sync::Arc;

use faer::{Mat, MatRef};

use super::error::Result;
use super::gpr::GpModel;
use super::kernel::CovarianceFunction;
use super::linalg::a_b;
use super::transfer::{ComponentPrediction, TransferGpr};

/// A dense matrix stored by rows, for the dot products of the query path.
#[derive(Debug, Clone)]
struct Rows {
    data: Vec<f64>,
    width: usize,
}

impl Rows {
    fn of(m: MatRef<'_, f64>) -> Self {
        let width = m.ncols();
        let data = (0..m.nrows())
            .flat_map(|i| (0..width).map(move |j| m[(i, j)]))
            .collect();
        Self { data, width }
    }

    fn rows(&self) -> usize {
        self.data.len() / self.width.max(1)
    }

    /// `out_i = row_i . v`.
    fn times(&self, v: &[f64], out: &mut [f64]) {
        for (o, row) in out.iter_mut().zip(self.data.chunks_exact(self.width)) {
            *o = dot(row, v);
        }
    }
}

/// A dot product in four independent sums, which the compiler vectorises.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (a4, a_rest) = a.split_at(a.len() - a.len() % 4);
    let (b4, b_rest) = b.split_at(a4.len());
    for (x, y) in a4.chunks_exact(4).zip(b4.chunks_exact(4)) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f64 = a_rest.iter().zip(b_rest).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// One source's query data, shared by its components.
#[derive(Debug, Clone)]
struct SourceQuery {
    source: Arc<GpModel>,
    /// `R` of [`GpModel::query_factor`] (r x basis size).
    factor: Rows,
    /// `(R psi(X_T))^T` (n_T x r): the target inputs' `V_T` in the
    /// factor's directions.
    target: Rows,
}

/// One component's query data.
#[derive(Debug, Clone)]
struct ComponentQuery {
    source: usize,
    lambda: f64,
    noise_t: f64,
    /// The lower factor of `B`, row i holding its first i + 1 entries.
    factor_b: Vec<f64>,
    beta: Vec<f64>,
}

/// The point-independent part of every component's prediction.
#[derive(Debug, Clone)]
pub struct Predictor {
    x_t: Mat<f64>,
    sources: Vec<SourceQuery>,
    components: Vec<ComponentQuery>,
}

/// What a source contributes at one point (§8, normalised units), and the
/// buffers its components reuse.
struct SourceTerms {
    /// `mu_S(x)`.
    mean: f64,
    /// `V_*^T V_*`.
    reduction: f64,
    /// `V_T^T V_*`.
    cross: Vec<f64>,
    /// `V_*`.
    v: Vec<f64>,
}

impl Predictor {
    /// The predictor of `components`, which share their target inputs.
    /// Components whose priors share a source model share its terms.
    pub fn new<'a>(components: impl IntoIterator<Item = &'a TransferGpr>) -> Result<Self> {
        let mut sources: Vec<SourceQuery> = Vec::new();
        let mut parts = Vec::new();
        let mut x_t = Mat::zeros(0, 0);
        for gpr in components {
            let prior = gpr.prior();
            let position = sources
                .iter()
                .position(|s| Arc::ptr_eq(&s.source, prior.source()));
            let source = match position {
                Some(i) => i,
                None => {
                    // Every component shares the target inputs.
                    x_t = prior.x_t().to_owned();
                    let model = prior.source().clone();
                    let factor = model.query_factor()?;
                    let target = a_b(factor.as_ref(), model.basis_features(prior.x_t()).as_ref());
                    sources.push(SourceQuery {
                        factor: Rows::of(factor.as_ref()),
                        target: Rows::of(target.transpose()),
                        source: model,
                    });
                    sources.len() - 1
                }
            };
            let l = gpr.b_factor().l();
            parts.push(ComponentQuery {
                source,
                lambda: gpr.lambda(),
                noise_t: gpr.normalised_noise(),
                factor_b: (0..l.nrows())
                    .flat_map(|i| (0..=i).map(move |j| l[(i, j)]))
                    .collect(),
                beta: gpr.beta().to_vec(),
            });
        }
        Ok(Self {
            x_t,
            sources,
            components: parts,
        })
    }

    /// Number of components.
    pub fn len(&self) -> usize {
        self.components.len()
    }

    /// Whether there are no components.
    pub fn is_empty(&self) -> bool {
        self.components.is_empty()
    }

    /// Each component's prediction at the rows of `x` (validated by the
    /// caller), physical units, in component order.
    pub fn predict(&self, x: MatRef<'_, f64>) -> Vec<ComponentPrediction> {
        let m = x.nrows();
        let n_t = self.x_t.nrows();
        let mut out: Vec<ComponentPrediction> = self
            .components
            .iter()
            .map(|_| ComponentPrediction {
                mean: Vec::with_capacity(m),
                latent_variance: Vec::with_capacity(m),
                variance: Vec::with_capacity(m),
            })
            .collect();
        let features: Vec<Mat<f64>> = self
            .sources
            .iter()
            .map(|s| s.source.basis_features(x))
            .collect();
        let k_t: Vec<Mat<f64>> = self
            .sources
            .iter()
            .map(|s| s.source.kernel().cross(self.x_t.as_ref(), x))
            .collect();
        let prior: Vec<Vec<f64>> = self
            .sources
            .iter()
            .map(|s| s.source.kernel().diag(x))
            .collect();
        let mut terms: Vec<SourceTerms> = self
            .sources
            .iter()
            .map(|s| SourceTerms {
                mean: 0.0,
                reduction: 0.0,
                cross: vec![0.0; n_t],
                v: vec![0.0; s.factor.rows()],
            })
            .collect();
        let mut c = vec![0.0; n_t];
        // p indexes a column of every source's matrices at once.
        #[allow(clippy::needless_range_loop)]
        for p in 0..m {
            for ((s, t), psi) in self.sources.iter().zip(&mut terms).zip(&features) {
                let psi = psi.col_as_slice(p);
                t.mean = dot(psi, s.source.mean_weights());
                s.factor.times(psi, &mut t.v);
                t.reduction = dot(&t.v, &t.v);
                s.target.times(&t.v, &mut t.cross);
            }
            for (q, o) in self.components.iter().zip(&mut out) {
                let t = &terms[q.source];
                let norm = self.sources[q.source].source.normalization();
                let (mean, var) =
                    q.at(t, k_t[q.source].col_as_slice(p), prior[q.source][p], &mut c);
                o.mean.push(norm.back(mean));
                o.latent_variance.push(norm.back_variance(var));
                o.variance.push(norm.back_variance(var + q.noise_t));
            }
        }
        out
    }
}

impl ComponentQuery {
    /// §8 at one point from its source's terms: `c* = K_T* - lam^2 V_T^T
    /// V_*`, `m = lam mu_S + c*^T beta`, `v = k** - lam^2 V_*^T V_* -
    /// |L_B^-1 c*|^2` (normalised units). `c` is scratch of length n_T.
    fn at(&self, t: &SourceTerms, k_t: &[f64], k_xx: f64, c: &mut [f64]) -> (f64, f64) {
        let l2 = self.lambda * self.lambda;
        for ((ci, k), v) in c.iter_mut().zip(k_t).zip(&t.cross) {
            *ci = k - l2 * v;
        }
        let mean = self.lambda * t.mean + dot(c, &self.beta);
        // Forward substitution in place: c <- L_B^-1 c*.
        let mut start = 0;
        let mut target_reduction = 0.0;
        for i in 0..c.len() {
            let row = &self.factor_b[start..start + i + 1];
            let zi = (c[i] - dot(&row[..i], &c[..i])) / row[i];
            c[i] = zi;
            target_reduction += zi * zi;
            start += i + 1;
        }
        (mean, (k_xx - l2 * t.reduction - target_reduction).max(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::Dataset;
    use crate::engine::fit::{FitOptions, fit_gpr};
    use crate::engine::kernel::KernelKind;
    use crate::engine::rng::SeededRng;
    use crate::engine::sparse_fit::SparseOptions;
    use crate::engine::transfer::TransferPrior;

    fn slip(n: usize, lo: f64, hi: f64, mid: f64, seed: u64) -> Dataset {
        let mut rng = SeededRng::new(seed);
        let rows: Vec<Vec<f64>> = (0..n).map(|_| vec![rng.uniform_in(lo, hi)]).collect();
        let y: Vec<f64> = rows
            .iter()
            .map(|r| 1.0 / (1.0 + (-(r[0] - mid) / 3.0).exp()) + 0.05 * rng.normal())
            .collect();
        Dataset::new(&rows, &y).expect("valid")
    }

    /// The shared, truncated query path gives each component's §8
    /// prediction (the per-component triangular solves of TransferGpr) to
    /// rounding, for exact and sparse sources, inside and far outside the
    /// data, and uses far fewer directions than samples.
    #[test]
    fn the_query_path_equals_each_components_own_prediction() {
        let exact = FitOptions::default();
        let sparse = FitOptions {
            sparse: SparseOptions {
                threshold: 100,
                inducing: 40,
                ..Default::default()
            },
            ..Default::default()
        };
        let target = slip(30, 0.0, 5.0, 14.0, 7);
        let mut gprs = Vec::new();
        let mut rows = Vec::new();
        for (i, (n, options)) in [(200, &exact), (150, &exact), (300, &sparse)]
            .into_iter()
            .enumerate()
        {
            let data = slip(n, 0.0, 28.0, 9.0 + 3.0 * i as f64, 100 + i as u64);
            let (model, _) = fit_gpr(data, KernelKind::SquaredExponential, options).expect("fits");
            let model = Arc::new(model);
            let r = model.query_factor().expect("factor").nrows();
            rows.push((model.n_training(), r));
            let prior = TransferPrior::new(model, target.x()).expect("prior");
            for lambda in [0.6, 0.8, 1.0] {
                gprs.push(
                    prior
                        .condition(lambda, 0.05, target.y())
                        .expect("conditions"),
                );
            }
        }
        let predictor = Predictor::new(&gprs).expect("builds");
        assert_eq!(predictor.len(), 9);
        assert_eq!(predictor.sources.len(), 3, "components share their source");
        for &(n, r) in &rows[..2] {
            assert!(r < n / 3, "{r} directions kept of {n}");
        }
        let x = Mat::from_fn(61, 1, |i, _| -60.0 + 2.0 * i as f64);
        let fast = predictor.predict(x.as_ref());
        for (gpr, got) in gprs.iter().zip(&fast) {
            let want = gpr.predict(x.as_ref()).expect("predicts");
            for i in 0..x.nrows() {
                let scale = want.latent_variance[i].max(1e-6);
                assert!((got.mean[i] - want.mean[i]).abs() < 1e-9, "mean at {i}");
                assert!(
                    (got.latent_variance[i] - want.latent_variance[i]).abs() < 1e-9 * scale,
                    "latent variance at {i}: {} vs {}",
                    got.latent_variance[i],
                    want.latent_variance[i]
                );
                assert!((got.variance[i] - want.variance[i]).abs() < 1e-9 * scale);
            }
        }
        eprintln!("directions kept (n, r): {rows:?}");
    }
}

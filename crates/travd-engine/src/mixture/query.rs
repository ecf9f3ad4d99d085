//! The query path of a conditioned MS-TGPR model (method.md §8.1):
//! everything that does not depend on the query point is made once, when
//! the model is built. Per point, the work that depends only on a source
//! (its basis, mean and share of the variance) is done once per source;
//! the components of a source that share the target noise share one
//! [`LambdaFamily`], so what depends on `B` is two matrix-vector products
//! per group, and each component costs O(n_T).

use std::sync::Arc;

use faer::{Mat, MatRef};
use pulp::Simd;

use crate::base::error::Result;
use crate::base::linalg::a_b;
use crate::base::simd::{MulAdd, Vectorizable, dot, dot4, vectorized};
use crate::gp::exact::GpModel;
use crate::gp::noise_growth::NoiseGrowth;
use crate::kernels::point_basis::PointBasis;
use crate::transfer::basis_form::BasisForm;
use crate::transfer::lambda_family::LambdaFamily;
use crate::transfer::prior::{Solution, TransferGpr, TransferPrior};

/// A dense matrix stored by rows, for the dot products of the query path.
#[derive(Debug, Clone)]
struct Rows {
    data: Vec<f64>,
    width: usize,
}

impl Rows {
    /// The rows of `m`.
    fn of(m: MatRef<'_, f64>) -> Self {
        Self::stacked(m, None)
    }

    /// The rows of `m`, then `last` as one more row.
    fn stacked(m: MatRef<'_, f64>, last: Option<&[f64]>) -> Self {
        let width = m.ncols();
        let mut data: Vec<f64> = (0..m.nrows())
            .flat_map(|i| (0..width).map(move |j| m[(i, j)]))
            .collect();
        data.extend(last.into_iter().flatten());
        Self { data, width }
    }

    fn rows(&self) -> usize {
        self.data.len() / self.width.max(1)
    }

    /// `out_i = row_i . v`, four rows at a time so each entry of `v` is
    /// loaded once for four rows; every row summed exactly as [`dot`] sums.
    #[inline(always)]
    fn times<M: MulAdd, S: Simd>(&self, simd: S, v: &[f64], out: &mut [f64]) {
        let w = self.width;
        if w == 0 {
            out.fill(0.0);
            return;
        }
        let mut blocks = self.data.chunks_exact(4 * w);
        let mut outs = out.chunks_exact_mut(4);
        for (o, block) in (&mut outs).zip(&mut blocks) {
            let (r0, rest) = block.split_at(w);
            let (r1, rest) = rest.split_at(w);
            let (r2, r3) = rest.split_at(w);
            let sums = dot4::<M, S>(simd, [r0, r1, r2, r3], v);
            o.copy_from_slice(&sums);
        }
        for (o, row) in outs
            .into_remainder()
            .iter_mut()
            .zip(blocks.remainder().chunks_exact(w))
        {
            *o = dot::<M, S>(simd, row, v);
        }
    }
}

/// Every component's Gaussian at a batch of points, point-major: entry
/// `i * K + k` is entry k of K at point i (a component, or one of its two
/// noise hypotheses), so a point's mixture is contiguous and blocks of
/// points concatenate.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ComponentTable {
    components: usize,
    /// Means.
    pub mean: Vec<f64>,
    /// Latent variances.
    pub latent_variance: Vec<f64>,
    /// Observation variances (latent + sigma_T^2).
    pub variance: Vec<f64>,
}

impl ComponentTable {
    /// An empty table for `components` components, with room for `points`.
    pub fn empty(components: usize, points: usize) -> Self {
        let n = components * points;
        Self {
            components,
            mean: Vec::with_capacity(n),
            latent_variance: Vec::with_capacity(n),
            variance: Vec::with_capacity(n),
        }
    }

    /// Number of points.
    pub fn points(&self) -> usize {
        self.mean.len() / self.components.max(1)
    }

    /// The next entry, in point-major order.
    pub fn push(&mut self, mean: f64, latent_variance: f64, variance: f64) {
        self.mean.push(mean);
        self.latent_variance.push(latent_variance);
        self.variance.push(variance);
    }

    /// `other`'s points after these.
    pub fn append(&mut self, other: Self) {
        self.mean.extend(other.mean);
        self.latent_variance.extend(other.latent_variance);
        self.variance.extend(other.variance);
    }
}

/// One source's query data, shared by its components.
#[derive(Debug, Clone)]
struct SourceQuery {
    source: Arc<GpModel>,
    /// `psi(.)`, the source posterior's basis.
    basis: PointBasis,
    /// `K(X_T, .)` under the source's kernel, or the target basis
    /// `psi(.)` of a target held in one (§8.4).
    target_kernel: PointBasis,
    /// The source's noise growth and the target inputs' box (§10.2).
    noise_growth: NoiseGrowth,
    noise_box: (Vec<f64>, Vec<f64>),
    /// `R` of [`GpModel::query_factor`] (r x basis size), then the mean
    /// weights as row r, so one pass over `psi(x)` gives `V_*` and
    /// `mu_S(x)`.
    factor: Rows,
}

/// The components of one source that share `C = K_TT + s2 I` (the same
/// target noise), so one [`LambdaFamily`] holds all their `B(lam)`.
#[derive(Debug, Clone)]
struct GroupQuery {
    source: usize,
    /// `W` (n_T x n_T), rows padded with zeros to a multiple of [`LANES`].
    /// Over a basis (§8.4), `[T^(1/2); W^T; I] L_P^-1` ((2m + r) x m),
    /// applied to `psi(x)`.
    whitening: Rows,
    /// `W V_T^T` in the factor's directions: `W (R psi(X_T))^T`
    /// (padded the same way, n_T x r). Over a basis, `[T^(1/2) N; W^T N;
    /// N]`.
    target: Rows,
}

/// What the components of a group share beyond their [`GroupQuery`].
#[derive(Debug, Clone)]
enum GroupFamily {
    Exact(LambdaFamily),
    /// The basis size m (§8.4).
    Basis(usize),
}

/// One component's query data in its group's coordinates.
#[derive(Debug, Clone)]
struct ComponentQuery {
    group: usize,
    lambda: f64,
    lambda2: f64,
    noise_t: f64,
    /// `eta` with `W^T eta = beta` (padded with zeros).
    eta: Vec<f64>,
    /// `1 / (1 - lam^2 d_k)` (padded with zeros).
    scale: Vec<f64>,
}

/// Vectors of n_T entries are padded to a multiple of this, so the
/// per-component loops run in whole vector registers.
const LANES: usize = 8;

/// The point-independent part of every component's prediction.
#[derive(Debug, Clone)]
pub struct Predictor {
    sources: Vec<SourceQuery>,
    groups: Vec<GroupQuery>,
    components: Vec<ComponentQuery>,
    /// Whether each component is given twice, with the target noise at its
    /// fitted level and then grown (§10.2).
    grown_noise: bool,
}

/// What a source contributes at one point (§8, normalised units).
struct SourceTerms {
    /// `psi(x)`.
    psi: Vec<f64>,
    /// `V_*`, then `mu_S(x)`.
    v: Vec<f64>,
    /// `K_T*`.
    k_t: Vec<f64>,
    /// `V_*^T V_*`.
    reduction: f64,
    /// `k(x, x)`.
    prior: f64,
    /// The target noise over its fitted level (§10.2).
    noise_scale: f64,
}

/// What a group contributes at one point: `c*` in its coordinates is
/// `W c* = a - lam^2 b`.
struct GroupTerms {
    /// `W K_T*`.
    a: Vec<f64>,
    /// `W V_T^T V_*`.
    b: Vec<f64>,
}

impl Predictor {
    /// The predictor of `components`, which share their target inputs.
    /// Components whose priors share a source model share its terms, and
    /// those that also share the target noise share one factorisation.
    /// With `grown_noise` every component is given twice: its observation
    /// variance with the target noise at its fitted level, then grown as
    /// its source's (§10.2).
    pub fn new<'a>(
        components: impl IntoIterator<Item = &'a TransferGpr>,
        grown_noise: bool,
    ) -> Result<Self> {
        let mut sources: Vec<SourceQuery> = Vec::new();
        let mut groups: Vec<(GroupQuery, f64, GroupFamily)> = Vec::new();
        let mut parts = Vec::new();
        for gpr in components {
            let prior = gpr.prior();
            let model = prior.source();
            let source = match sources.iter().position(|s| Arc::ptr_eq(&s.source, model)) {
                Some(at) => at,
                None => {
                    sources.push(SourceQuery {
                        basis: model.point_basis(),
                        target_kernel: match prior.basis_form() {
                            Some(form) => form.point_basis(model),
                            None => PointBasis::kernel_against(model.kernel(), prior.x_t()),
                        },
                        noise_growth: model.noise_growth().clone(),
                        noise_box: prior.noise_box(),
                        factor: Rows::stacked(
                            model.query_factor()?.as_ref(),
                            Some(model.mean_weights()),
                        ),
                        source: model.clone(),
                    });
                    sources.len() - 1
                }
            };
            // B = K_TT - lam^2 G + (s2_T + jitter) I: the group's C holds
            // the whole diagonal shift, so the family reproduces B exactly.
            let shift = match gpr.solution() {
                Solution::Exact { chol_b, .. } => gpr.normalised_noise() + chol_b.jitter(),
                Solution::Basis { .. } => gpr.normalised_noise(),
            };
            let group = match groups
                .iter()
                .position(|(g, s, _)| g.source == source && s.to_bits() == shift.to_bits())
            {
                Some(at) => at,
                None => {
                    groups.push(match (gpr.solution(), prior.basis_form()) {
                        (Solution::Basis { t_half, w, .. }, Some(form)) => {
                            basis_group_query(form, t_half.as_ref(), w.as_ref(), source, shift)
                        }
                        _ => group_query(prior, source, shift)?,
                    });
                    groups.len() - 1
                }
            };
            let n_pad = groups[group].0.whitening.rows();
            let l2 = gpr.lambda() * gpr.lambda();
            let (mut eta, mut scale) = coordinates(&groups[group].2, gpr, l2)?;
            eta.resize(n_pad, 0.0);
            scale.resize(n_pad, 0.0);
            parts.push(ComponentQuery {
                group,
                lambda: gpr.lambda(),
                lambda2: l2,
                noise_t: gpr.normalised_noise(),
                eta,
                scale,
            });
        }
        Ok(Self {
            sources,
            groups: groups.into_iter().map(|(g, _, _)| g).collect(),
            components: parts,
            grown_noise,
        })
    }

    /// Number of entries per point: the components, twice with
    /// `grown_noise`.
    pub fn len(&self) -> usize {
        self.components.len() * if self.grown_noise { 2 } else { 1 }
    }

    /// Whether there are no components.
    pub fn is_empty(&self) -> bool {
        self.components.is_empty()
    }

    /// Every component's prediction at the rows of `x` (validated by the
    /// caller), physical units.
    pub fn predict(&self, x: MatRef<'_, f64>) -> ComponentTable {
        let mut out = ComponentTable::empty(self.len(), x.nrows());
        let mut sources: Vec<SourceTerms> = self
            .sources
            .iter()
            .map(|s| SourceTerms {
                psi: vec![0.0; s.basis.len()],
                v: vec![0.0; s.factor.rows()],
                k_t: vec![0.0; s.target_kernel.len()],
                reduction: 0.0,
                prior: 0.0,
                noise_scale: 1.0,
            })
            .collect();
        let mut groups: Vec<GroupTerms> = self
            .groups
            .iter()
            .map(|g| GroupTerms {
                a: vec![0.0; g.whitening.rows()],
                b: vec![0.0; g.whitening.rows()],
            })
            .collect();
        vectorized(PredictBody {
            predictor: self,
            x,
            sources: &mut sources,
            groups: &mut groups,
            out: &mut out,
        });
        out
    }
}

/// [`Predictor::predict`]'s loop over the points, compiled for the best
/// instruction set (see [`vectorized`]).
struct PredictBody<'a> {
    predictor: &'a Predictor,
    x: MatRef<'a, f64>,
    sources: &'a mut [SourceTerms],
    groups: &'a mut [GroupTerms],
    out: &'a mut ComponentTable,
}

impl Vectorizable for PredictBody<'_> {
    type Output = ();

    #[inline(always)]
    fn run<M: MulAdd, S: Simd>(self, simd: S) {
        let Self {
            predictor,
            x,
            sources,
            groups,
            out,
        } = self;
        let mut point = vec![0.0; x.ncols()];
        for p in 0..x.nrows() {
            for (j, v) in point.iter_mut().enumerate() {
                *v = x[(p, j)];
            }
            for (s, t) in predictor.sources.iter().zip(sources.iter_mut()) {
                s.at::<M, S>(simd, &point, t);
            }
            for (g, t) in predictor.groups.iter().zip(groups.iter_mut()) {
                g.at::<M, S>(simd, &sources[g.source], t);
            }
            for q in &predictor.components {
                let s = predictor.groups[q.group].source;
                let (mean, var) = q.at::<M, S>(simd, &sources[s], &groups[q.group]);
                let norm = predictor.sources[s].source.normalization();
                let (mean, latent) = (norm.back(mean), norm.back_variance(var));
                out.push(mean, latent, norm.back_variance(var + q.noise_t));
                if predictor.grown_noise {
                    let grown = q.noise_t * sources[s].noise_scale;
                    out.push(mean, latent, norm.back_variance(var + grown));
                }
            }
        }
    }
}

/// A component's `eta` and `scale` in its group's coordinates.
fn coordinates(family: &GroupFamily, gpr: &TransferGpr, l2: f64) -> Result<(Vec<f64>, Vec<f64>)> {
    Ok(match (family, gpr.solution()) {
        (GroupFamily::Exact(family), Solution::Exact { beta, .. }) => (
            family.coordinates(beta),
            family.d().iter().map(|d| 1.0 / (1.0 - l2 * d)).collect(),
        ),
        (
            GroupFamily::Basis(m),
            Solution::Basis {
                scale, h, eta_mid, ..
            },
        ) => {
            // g = [T^(1/2) s; W^T s; s]: eta = [0; c o Q^T N^T h; h],
            // scale = [1; c; 0] (§8.4).
            let mut eta = vec![0.0; *m];
            eta.extend_from_slice(eta_mid);
            eta.extend_from_slice(h);
            let mut weights = vec![1.0; *m];
            weights.extend_from_slice(scale);
            weights.resize(2 * m + scale.len(), 0.0);
            (eta, weights)
        }
        _ => {
            return Err(crate::base::error::EngineError::InvalidParameter {
                name: "transfer component",
                reason: "grouped with components of another form".into(),
            });
        }
    })
}

/// The group of a target held in a basis (§8.4): `g = [T^(1/2) s; W^T
/// s; s]`, `s = phi - lam^2 N V_*`, from `a = [T^(1/2); W^T; I] phi`,
/// `phi = L_P^-1 psi(x)`, and `b = [T^(1/2) N; W^T N; N] V_*`.
fn basis_group_query(
    form: &BasisForm,
    t_half: MatRef<'_, f64>,
    w: MatRef<'_, f64>,
    source: usize,
    shift: f64,
) -> (GroupQuery, f64, GroupFamily) {
    let m = form.size();
    let r = w.ncols();
    let rows = 2 * m + r;
    let n_pad = rows.div_ceil(LANES) * LANES;
    let stacked = |x: MatRef<'_, f64>| {
        let (top, mid) = (a_b(t_half, x), a_b(w.transpose(), x));
        Mat::from_fn(n_pad, x.ncols(), |i, j| {
            if i < m {
                top[(i, j)]
            } else if i < m + r {
                mid[(i - m, j)]
            } else if i < rows {
                x[(i - m - r, j)]
            } else {
                0.0
            }
        })
    };
    let identity = Mat::from_fn(m, m, |i, j| f64::from(u8::from(i == j)));
    let whitening = form.times_lower_inverse(stacked(identity.as_ref()).as_ref());
    let group = GroupQuery {
        source,
        whitening: Rows::of(whitening.as_ref()),
        target: Rows::of(stacked(form.n()).as_ref()),
    };
    (group, shift, GroupFamily::Basis(m))
}

/// A group's query data and its family, for the source at `source` and
/// the diagonal `shift` of its components' `B`.
fn group_query(
    prior: &TransferPrior,
    source: usize,
    shift: f64,
) -> Result<(GroupQuery, f64, GroupFamily)> {
    let (Some(k_tt), Some(g)) = (prior.k_tt(), prior.g()) else {
        return Err(crate::base::error::EngineError::InvalidParameter {
            name: "transfer component",
            reason: "a target held in a basis has no exact family".into(),
        });
    };
    let n_t = k_tt.nrows();
    let c = Mat::from_fn(n_t, n_t, |i, j| {
        k_tt[(i, j)] + if i == j { shift } else { 0.0 }
    });
    let family = LambdaFamily::new(c.as_ref(), g)?;
    let model = prior.source();
    let factor = model.query_factor()?;
    let v_t = a_b(factor.as_ref(), model.basis_features(prior.x_t()).as_ref());
    let w = family.whitening();
    let target = a_b(w.as_ref(), v_t.transpose());
    let n_pad = n_t.div_ceil(LANES) * LANES;
    let padded = |m: Mat<f64>| {
        Mat::from_fn(
            n_pad,
            m.ncols(),
            |i, j| if i < n_t { m[(i, j)] } else { 0.0 },
        )
    };
    let group = GroupQuery {
        source,
        whitening: Rows::of(padded(w).as_ref()),
        target: Rows::of(padded(target).as_ref()),
    };
    Ok((group, shift, GroupFamily::Exact(family)))
}

impl SourceQuery {
    /// The source's terms at `point`.
    #[inline(always)]
    fn at<M: MulAdd, S: Simd>(&self, simd: S, point: &[f64], t: &mut SourceTerms) {
        self.basis.fill::<M>(point, &mut t.psi);
        self.factor.times::<M, S>(simd, &t.psi, &mut t.v);
        let r = t.v.len() - 1;
        t.reduction = dot::<M, S>(simd, &t.v[..r], &t.v[..r]);
        self.target_kernel.fill::<M>(point, &mut t.k_t);
        t.prior = self.source.kernel().variance_at(point);
        t.noise_scale = self
            .noise_growth
            .factor(point, &self.noise_box.0, &self.noise_box.1);
    }
}

impl GroupQuery {
    /// The group's terms from its source's.
    #[inline(always)]
    fn at<M: MulAdd, S: Simd>(&self, simd: S, source: &SourceTerms, t: &mut GroupTerms) {
        self.whitening.times::<M, S>(simd, &source.k_t, &mut t.a);
        let r = source.v.len() - 1;
        self.target.times::<M, S>(simd, &source.v[..r], &mut t.b);
    }
}

impl ComponentQuery {
    /// §8 at one point in the group's coordinates: with `g = W c* = a -
    /// lam^2 b`, `m = lam mu_S + g^T eta` and `c*^T B^-1 c* = sum_k g_k^2
    /// / (1 - lam^2 d_k)`, so `v = k** - lam^2 V_*^T V_* - that`
    /// (normalised units).
    #[inline(always)]
    fn at<M: MulAdd, S: Simd>(
        &self,
        simd: S,
        source: &SourceTerms,
        group: &GroupTerms,
    ) -> (f64, f64) {
        // Every vector is padded to a multiple of LANES, so no tails.
        let (a, _) = S::as_simd_f64s(&group.a);
        let (b, _) = S::as_simd_f64s(&group.b);
        let (eta, _) = S::as_simd_f64s(&self.eta);
        let (scale, _) = S::as_simd_f64s(&self.scale);
        let minus_l2 = simd.splat_f64s(-self.lambda2);
        let mut mean = simd.splat_f64s(0.0);
        let mut reduction = mean;
        for (((a, b), eta), scale) in a.iter().zip(b).zip(eta).zip(scale) {
            let g = simd.mul_add_e_f64s(minus_l2, *b, *a);
            mean = simd.mul_add_e_f64s(g, *eta, mean);
            reduction = simd.mul_add_e_f64s(simd.mul_f64s(g, g), *scale, reduction);
        }
        let mu_s = source.v[source.v.len() - 1];
        let mean = M::mul_add(self.lambda, mu_s, simd.reduce_sum_f64s(mean));
        let var = source.prior - self.lambda2 * source.reduction - simd.reduce_sum_f64s(reduction);
        (mean, var.max(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::data::Dataset;
    use crate::base::rng::SeededRng;
    use crate::hyper::fit::fit_gpr;
    use crate::hyper::options::FitOptions;
    use crate::hyper::options::SparseOptions;
    use crate::kernels::kernel::KernelKind;
    use crate::transfer::prior::TransferPrior;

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
        let predictor = Predictor::new(&gprs, true).expect("builds");
        assert_eq!(predictor.len(), 18, "each component under both noises");
        assert_eq!(predictor.sources.len(), 3, "components share their source");
        assert_eq!(
            predictor.groups.len(),
            3,
            "and, with one target noise, its family"
        );
        for &(n, r) in &rows[..2] {
            assert!(r < n / 3, "{r} directions kept of {n}");
        }
        let x = Mat::from_fn(61, 1, |i, _| -60.0 + 2.0 * i as f64);
        let fast = predictor.predict(x.as_ref());
        let k = predictor.len();
        assert_eq!(fast.points(), x.nrows());
        let mut grew = 0;
        for (c, gpr) in gprs.iter().enumerate() {
            let want = gpr.predict(x.as_ref()).expect("predicts");
            let grown = gpr.grown_noise_variance(x.as_ref());
            for (i, &grown) in grown.iter().enumerate() {
                let at = i * k + 2 * c;
                let scale = want.latent_variance[i].max(1e-6);
                assert!((fast.mean[at] - want.mean[i]).abs() < 1e-9, "mean at {i}");
                assert!(
                    (fast.latent_variance[at] - want.latent_variance[i]).abs() < 1e-9 * scale,
                    "latent variance at {i}: {} vs {}",
                    fast.latent_variance[at],
                    want.latent_variance[i]
                );
                assert!((fast.variance[at] - want.variance[i]).abs() < 1e-9 * scale);
                // The twin: the same latent Gaussian, the noise grown.
                assert_eq!(fast.mean[at + 1], fast.mean[at]);
                assert_eq!(fast.latent_variance[at + 1], fast.latent_variance[at]);
                let twin = want.latent_variance[i] + grown;
                assert!((fast.variance[at + 1] - twin).abs() < 1e-9 * twin);
                let fitted = want.variance[i] - want.latent_variance[i];
                grew += usize::from((grown - fitted).abs() > 0.01 * fitted);
            }
        }
        assert!(
            grew > 0,
            "the grown noise differs outside the target's inputs"
        );
        eprintln!("directions kept (n, r): {rows:?}");
    }

    /// Over a target basis (§8.4) the query path still gives each
    /// component's own prediction to rounding, with one group per source
    /// and target noise.
    #[test]
    fn over_a_target_basis_the_query_path_equals_each_components_prediction() {
        let target = slip(450, -2.0, 8.0, 14.0, 8);
        let mut gprs = Vec::new();
        for (i, kind) in [KernelKind::SquaredExponential, KernelKind::LinearSe]
            .into_iter()
            .enumerate()
        {
            let data = slip(200, 0.0, 28.0, 10.0 + 3.0 * i as f64, 200 + i as u64);
            let (model, _) = fit_gpr(data, kind, &FitOptions::default()).expect("fits");
            let prior = TransferPrior::new(Arc::new(model), target.x()).expect("prior");
            assert!(prior.basis_form().is_some());
            for (lambda, sigma) in [(0.0, 0.05), (0.8, 0.05), (0.95, 0.05), (0.9, 0.1)] {
                gprs.push(
                    prior
                        .condition(lambda, sigma, target.y())
                        .expect("conditions"),
                );
            }
        }
        let predictor = Predictor::new(&gprs, false).expect("builds");
        assert_eq!(predictor.groups.len(), 4, "(source, noise) pairs");
        let x = Mat::from_fn(41, 1, |i, _| -20.0 + 1.5 * i as f64);
        let fast = predictor.predict(x.as_ref());
        let k = predictor.len();
        for (c, gpr) in gprs.iter().enumerate() {
            let want = gpr.predict(x.as_ref()).expect("predicts");
            for i in 0..x.nrows() {
                let at = i * k + c;
                let scale = want.latent_variance[i].max(1e-6);
                assert!(
                    (fast.mean[at] - want.mean[i]).abs() < 1e-8,
                    "component {c} mean at {i}: {} vs {}",
                    fast.mean[at],
                    want.mean[i]
                );
                assert!(
                    (fast.latent_variance[at] - want.latent_variance[i]).abs() < 1e-8 * scale,
                    "component {c} latent variance at {i}: {} vs {}",
                    fast.latent_variance[at],
                    want.latent_variance[i]
                );
            }
        }
    }
}

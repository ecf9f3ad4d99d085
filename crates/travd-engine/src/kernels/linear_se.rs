//! eq. 4 plus eq. 3 (method.md §2.1): a line and a smooth departure from
//! it. Power rises linearly with the slope on firm ground and bends upward
//! where the wheels start to slip; the linear kernel alone cannot hold the
//! bend, so a target's gentle samples fix a line that every source then
//! extrapolates alike.

use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::kernels::covariance::CovarianceFunction;
use crate::kernels::linear::Linear;
use crate::kernels::squared_exponential::SquaredExponential;

/// `k(x,x') = a3 + a4 x^T x' + a1 exp(-(x-x')^T diag(a2) (x-x'))`.
/// Serialises flat, as its four hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearSe {
    /// Offset variance a3 (the linear part).
    pub a3: f64,
    /// Slope variance a4 (the linear part).
    pub a4: f64,
    /// Signal variance a1 of the departure (the SE part).
    pub a1: f64,
    /// Inverse squared length scales a2 of the departure, one per feature.
    pub a2: Vec<f64>,
}

impl LinearSe {
    /// The linear part.
    pub fn linear(&self) -> Linear {
        Linear {
            a3: self.a3,
            a4: self.a4,
        }
    }

    /// The SE part.
    pub fn se(&self) -> SquaredExponential {
        SquaredExponential {
            a1: self.a1,
            a2: self.a2.clone(),
        }
    }

    /// From log hyperparameters in [`CovarianceFunction::log_params`]'s
    /// order: `[a3, a4, a1, a2...]`.
    pub fn from_log_params(p: &[f64]) -> Self {
        Self {
            a3: p[0].exp(),
            a4: p[1].exp(),
            a1: p[2].exp(),
            a2: p[3..].iter().map(|v| v.exp()).collect(),
        }
    }
}

/// `a + b`, entry by entry, into `a`.
fn add_into(a: &mut Mat<f64>, b: MatRef<'_, f64>) {
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            a[(i, j)] += b[(i, j)];
        }
    }
}

impl CovarianceFunction for LinearSe {
    fn log_params(&self) -> Vec<f64> {
        let mut p = self.linear().log_params();
        p.extend(self.se().log_params());
        p
    }

    fn cross(&self, a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
        let mut k = self.linear().cross(a, b);
        add_into(&mut k, self.se().cross(a, b).as_ref());
        k
    }

    fn diag(&self, a: MatRef<'_, f64>) -> Vec<f64> {
        self.linear()
            .diag(a)
            .into_iter()
            .zip(self.se().diag(a))
            .map(|(l, s)| l + s)
            .collect()
    }

    fn gram_lower(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        let mut k = self.linear().gram(x);
        add_into(&mut k, self.se().gram_lower(x).as_ref());
        k
    }

    fn contract_gradient_gram(
        &self,
        x: MatRef<'_, f64>,
        _k: MatRef<'_, f64>,
        q: MatRef<'_, f64>,
    ) -> Vec<f64> {
        // Each part's derivatives are its own: the SE part's need its own
        // matrix, made again rather than taken as the sum minus the line
        // (which would cancel digits where the line dominates).
        let (linear, se) = (self.linear(), self.se());
        let mut g = linear.contract_gradient_gram(x, linear.gram(x).as_ref(), q);
        g.extend(se.contract_gradient_gram(x, se.gram_lower(x).as_ref(), q));
        g
    }

    fn contract_gradient(
        &self,
        a: MatRef<'_, f64>,
        b: MatRef<'_, f64>,
        _k: MatRef<'_, f64>,
        q: MatRef<'_, f64>,
    ) -> Vec<f64> {
        let (linear, se) = (self.linear(), self.se());
        let mut g = linear.contract_gradient(a, b, linear.cross(a, b).as_ref(), q);
        g.extend(se.contract_gradient(a, b, se.cross(a, b).as_ref(), q));
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::kernel::Kernel;

    fn kernel() -> LinearSe {
        LinearSe {
            a3: 0.4,
            a4: 0.03,
            a1: 0.6,
            a2: vec![0.05, 0.2],
        }
    }

    /// The sum's matrix is the parts' sum, its gradient contraction the
    /// parts' contractions side by side, in the order of its log
    /// parameters, both forms alike.
    #[test]
    fn the_sum_is_its_parts() {
        let k = kernel();
        let x = Mat::from_fn(17, 2, |i, j| ((i * 3 + j * 5) % 7) as f64 * 1.3 - 2.0);
        let q = Mat::from_fn(17, 17, |i, j| ((i + j) % 5) as f64 * 0.2 - 0.4);
        let (lin, se) = (k.linear(), k.se());
        let want = {
            let mut m = lin.cross(x.as_ref(), x.as_ref());
            add_into(&mut m, se.cross(x.as_ref(), x.as_ref()).as_ref());
            m
        };
        let got = k.cross(x.as_ref(), x.as_ref());
        let lower = k.gram_lower(x.as_ref());
        for j in 0..17 {
            for i in j..17 {
                assert!((got[(i, j)] - want[(i, j)]).abs() < 1e-14);
                assert!((lower[(i, j)] - want[(i, j)]).abs() < 1e-14);
            }
        }
        let mut parts = lin.contract_gradient(
            x.as_ref(),
            x.as_ref(),
            lin.cross(x.as_ref(), x.as_ref()).as_ref(),
            q.as_ref(),
        );
        parts.extend(se.contract_gradient(
            x.as_ref(),
            x.as_ref(),
            se.cross(x.as_ref(), x.as_ref()).as_ref(),
            q.as_ref(),
        ));
        let full = k.contract_gradient(x.as_ref(), x.as_ref(), got.as_ref(), q.as_ref());
        let half = k.contract_gradient_gram(x.as_ref(), lower.as_ref(), q.as_ref());
        assert_eq!(parts.len(), 2 + 1 + 2);
        for ((p, f), h) in parts.iter().zip(&full).zip(&half) {
            assert!((p - f).abs() <= 1e-12 * p.abs().max(1.0));
            assert!((p - h).abs() <= 1e-12 * p.abs().max(1.0), "{p} vs {h}");
        }
        let back = LinearSe::from_log_params(&k.log_params());
        assert!((back.a3 - k.a3).abs() < 1e-15 && (back.a2[1] - k.a2[1]).abs() < 1e-15);
    }

    /// The sum holds the line as the case a1 -> 0, so its fitted log
    /// marginal likelihood is not below the line's on a line; on power
    /// that bends upward with the slope (the demo library's shape, a line
    /// plus a sigmoid where slip rises, here of 8 W under noise of 1.4 W)
    /// it is well above, and its mean follows the bend: its worst error
    /// on 0-30 deg is under half the line's.
    #[test]
    fn the_sum_fits_a_bend_the_line_cannot_and_loses_nothing_on_a_line() {
        use crate::base::data::Dataset;
        use crate::base::rng::SeededRng;
        use crate::hyper::fit::fit_gpr;
        use crate::hyper::options::FitOptions;
        use crate::kernels::kernel::KernelKind;
        let mut rng = SeededRng::new(11);
        let x: Vec<f64> = (0..150).map(|i| 30.0 * i as f64 / 149.0).collect();
        let noise: Vec<f64> = x.iter().map(|_| 1.4 * rng.normal()).collect();
        let bend = |p: f64| 8.0 / (1.0 + (-(p - 15.0) / 3.0).exp());
        let rows: Vec<Vec<f64>> = x.iter().map(|&p| vec![p]).collect();
        let fit = |y: Vec<f64>, kind| {
            let data = Dataset::new(&rows, &y).expect("valid");
            fit_gpr(data, kind, &FitOptions::default()).expect("fits").0
        };
        let bent: Vec<f64> = x
            .iter()
            .zip(&noise)
            .map(|(&p, e)| 22.0 + 1.3 * p + bend(p) + e)
            .collect();
        let straight: Vec<f64> = x
            .iter()
            .zip(&noise)
            .map(|(&p, e)| 22.0 + 1.3 * p + e)
            .collect();
        let (line, sum) = (
            fit(bent.clone(), KernelKind::Linear),
            fit(bent, KernelKind::LinearSe),
        );
        let (l, s) = (
            line.log_marginal_likelihood(),
            sum.log_marginal_likelihood(),
        );
        assert!(s > l + 3.0, "bent: sum {s} against line {l}");
        // The worst error of each mean against the true curve on 0..30.
        let grid = Mat::from_fn(13, 1, |i, _| 2.5 * i as f64);
        let worst = |model: &crate::gp::exact::GpModel| {
            let mean = model.predict(grid.as_ref()).expect("predicts").mean;
            (0..13)
                .map(|i| {
                    let p = grid[(i, 0)];
                    (mean[i] - (22.0 + 1.3 * p + bend(p))).abs()
                })
                .fold(0.0, f64::max)
        };
        let (line_error, sum_error) = (worst(&line), worst(&sum));
        eprintln!("worst error: line {line_error:.3} W, sum {sum_error:.3} W");
        assert!(
            sum_error < 0.5 * line_error,
            "line {line_error}, sum {sum_error}"
        );
        let (l, s) = (
            fit(straight.clone(), KernelKind::Linear).log_marginal_likelihood(),
            fit(straight, KernelKind::LinearSe).log_marginal_likelihood(),
        );
        assert!(s >= l - 1e-3, "straight: sum {s} against line {l}");
    }

    /// The export's flat form reads back as the sum, and the one-family
    /// forms still read back as their families.
    #[test]
    fn each_family_reads_back_as_itself() {
        for kernel in [
            Kernel::LinearSe(kernel()),
            Kernel::SquaredExponential(kernel().se()),
            Kernel::Linear(kernel().linear()),
        ] {
            let json = serde_json::to_string(&kernel).expect("serialises");
            let back: Kernel = serde_json::from_str(&json).expect("parses");
            assert_eq!(back, kernel, "{json}");
        }
        let json = serde_json::to_value(Kernel::LinearSe(kernel())).expect("serialises");
        assert_eq!(json["a3"], 0.4);
        assert_eq!(json["a2"][1], 0.2);
    }
}

//! Box-constrained L-BFGS (projected two-loop recursion with a backtracking
//! Armijo search). Written here rather than taken from a crate because the
//! fitter needs two things crates do not give together: an objective that may
//! fail (a matrix that will not factor is "step too far", not an abort), and a
//! resumable state so hopeless restarts can be pruned after a few iterations.

/// Lower and upper bounds per coordinate.
#[derive(Debug, Clone)]
pub struct Bounds {
    /// Lower bounds.
    pub lo: Vec<f64>,
    /// Upper bounds.
    pub hi: Vec<f64>,
}

impl Bounds {
    fn clamp(&self, x: &mut [f64]) {
        for (i, v) in x.iter_mut().enumerate() {
            *v = v.clamp(self.lo[i], self.hi[i]);
        }
    }
}

/// Stopping rules.
#[derive(Debug, Clone, Copy)]
pub struct Tolerances {
    /// Stop when the projected gradient's largest entry is below this.
    pub gradient: f64,
    /// Stop when an iteration improves f by less than this, relative.
    pub relative_decrease: f64,
    /// Most iterations in all.
    pub max_iterations: usize,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self {
            gradient: 1e-7,
            relative_decrease: 1e-12,
            max_iterations: 300,
        }
    }
}

const MEMORY: usize = 8;

/// The state of one minimisation, resumable between calls to [`advance`].
///
/// [`advance`]: MinimizerState::advance
#[derive(Debug, Clone)]
pub struct MinimizerState {
    /// Current point.
    pub x: Vec<f64>,
    /// Objective at `x`.
    pub f: f64,
    g: Vec<f64>,
    s_hist: Vec<Vec<f64>>,
    y_hist: Vec<Vec<f64>>,
    /// Iterations done.
    pub iterations: usize,
    /// Objective evaluations done.
    pub evaluations: usize,
    /// Whether a stopping rule has fired.
    pub finished: bool,
}

/// An objective that returns value and gradient, or `None` where it cannot
/// be evaluated (treated as +infinity by the line search).
pub trait Objective {
    /// f(x) and grad f(x).
    fn evaluate(&self, x: &[f64]) -> Option<(f64, Vec<f64>)>;
}

impl<F: Fn(&[f64]) -> Option<(f64, Vec<f64>)>> Objective for F {
    fn evaluate(&self, x: &[f64]) -> Option<(f64, Vec<f64>)> {
        self(x)
    }
}

impl MinimizerState {
    /// Starts at `x0` (clamped into the bounds); `None` if f is not finite there.
    pub fn start(objective: &impl Objective, bounds: &Bounds, mut x0: Vec<f64>) -> Option<Self> {
        bounds.clamp(&mut x0);
        let (f, g) = objective.evaluate(&x0)?;
        Some(Self {
            x: x0,
            f,
            g,
            s_hist: Vec::new(),
            y_hist: Vec::new(),
            iterations: 0,
            evaluations: 1,
            finished: false,
        })
    }

    fn projected_gradient_norm(&self, bounds: &Bounds) -> f64 {
        self.g
            .iter()
            .enumerate()
            .map(|(i, &g)| {
                let at_lo = self.x[i] <= bounds.lo[i] && g > 0.0;
                let at_hi = self.x[i] >= bounds.hi[i] && g < 0.0;
                if at_lo || at_hi { 0.0 } else { g.abs() }
            })
            .fold(0.0, f64::max)
    }

    fn direction(&self, bounds: &Bounds) -> Vec<f64> {
        let n = self.x.len();
        let free: Vec<bool> = (0..n)
            .map(|i| {
                !((self.x[i] <= bounds.lo[i] && self.g[i] > 0.0)
                    || (self.x[i] >= bounds.hi[i] && self.g[i] < 0.0))
            })
            .collect();
        let masked = |v: &[f64]| -> Vec<f64> {
            v.iter()
                .zip(&free)
                .map(|(x, &f)| if f { *x } else { 0.0 })
                .collect()
        };
        let dotm = |a: &[f64], b: &[f64]| -> f64 { a.iter().zip(b).map(|(x, y)| x * y).sum() };
        let mut q = masked(&self.g);
        let m = self.s_hist.len();
        let mut alphas = vec![0.0; m];
        let pairs: Vec<(Vec<f64>, Vec<f64>)> = (0..m)
            .map(|k| (masked(&self.s_hist[k]), masked(&self.y_hist[k])))
            .collect();
        for k in (0..m).rev() {
            let (s, y) = &pairs[k];
            let sy = dotm(s, y);
            if sy <= 0.0 {
                continue;
            }
            alphas[k] = dotm(s, &q) / sy;
            for i in 0..n {
                q[i] -= alphas[k] * y[i];
            }
        }
        let gamma = pairs
            .last()
            .map(|(s, y)| {
                let yy = dotm(y, y);
                if yy > 0.0 { dotm(s, y) / yy } else { 1.0 }
            })
            .filter(|g| *g > 0.0)
            .unwrap_or(1.0);
        for v in q.iter_mut() {
            *v *= gamma;
        }
        for k in 0..m {
            let (s, y) = &pairs[k];
            let sy = dotm(s, y);
            if sy <= 0.0 {
                continue;
            }
            let beta = dotm(y, &q) / sy;
            for i in 0..n {
                q[i] += (alphas[k] - beta) * s[i];
            }
        }
        q.iter().map(|v| -v).collect()
    }

    /// Runs up to `iterations` more iterations (or until a stopping rule).
    pub fn advance(
        &mut self,
        objective: &impl Objective,
        bounds: &Bounds,
        tol: &Tolerances,
        iterations: usize,
    ) {
        for _ in 0..iterations {
            if self.finished || self.iterations >= tol.max_iterations {
                self.finished = true;
                return;
            }
            if self.projected_gradient_norm(bounds) < tol.gradient {
                self.finished = true;
                return;
            }
            if !self.iterate(objective, bounds, tol) {
                self.finished = true;
                return;
            }
        }
    }

    /// One iteration; false when no step makes progress.
    fn iterate(&mut self, objective: &impl Objective, bounds: &Bounds, tol: &Tolerances) -> bool {
        for attempt in 0..2 {
            let mut d = self.direction(bounds);
            let mut slope: f64 = d.iter().zip(&self.g).map(|(a, b)| a * b).sum();
            if slope.is_nan() || slope >= 0.0 || attempt == 1 {
                // Not a descent direction: fall back to steepest descent.
                self.s_hist.clear();
                self.y_hist.clear();
                d = self.direction(bounds);
                slope = d.iter().zip(&self.g).map(|(a, b)| a * b).sum();
                if slope.is_nan() || slope >= 0.0 {
                    return false;
                }
            }
            let dnorm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
            let mut t = if self.s_hist.is_empty() {
                (1.0 / dnorm).min(1.0)
            } else {
                1.0
            };
            for _ in 0..40 {
                let mut x_new: Vec<f64> = self.x.iter().zip(&d).map(|(x, d)| x + t * d).collect();
                bounds.clamp(&mut x_new);
                let step: Vec<f64> = x_new.iter().zip(&self.x).map(|(a, b)| a - b).collect();
                let decrease: f64 = step.iter().zip(&self.g).map(|(s, g)| s * g).sum();
                if step.iter().all(|s| *s == 0.0) {
                    break;
                }
                self.evaluations += 1;
                if let Some((f_new, g_new)) = objective.evaluate(&x_new)
                    && f_new.is_finite()
                    && f_new <= self.f + 1e-4 * decrease
                {
                    let yk: Vec<f64> = g_new.iter().zip(&self.g).map(|(a, b)| a - b).collect();
                    let sy: f64 = step.iter().zip(&yk).map(|(a, b)| a * b).sum();
                    if sy > 1e-12 {
                        self.s_hist.push(step);
                        self.y_hist.push(yk);
                        if self.s_hist.len() > MEMORY {
                            self.s_hist.remove(0);
                            self.y_hist.remove(0);
                        }
                    }
                    let improvement = self.f - f_new;
                    self.x = x_new;
                    self.f = f_new;
                    self.g = g_new;
                    self.iterations += 1;
                    if improvement <= tol.relative_decrease * (1.0 + self.f.abs()) {
                        self.finished = true;
                    }
                    return true;
                }
                t *= 0.5;
            }
            if self.s_hist.is_empty() {
                return false;
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimises_rosenbrock() {
        let f = |x: &[f64]| {
            let (a, b) = (x[0], x[1]);
            let v = (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2);
            let g = vec![
                -2.0 * (1.0 - a) - 400.0 * a * (b - a * a),
                200.0 * (b - a * a),
            ];
            Some((v, g))
        };
        let bounds = Bounds {
            lo: vec![-5.0, -5.0],
            hi: vec![5.0, 5.0],
        };
        let mut s = MinimizerState::start(&f, &bounds, vec![-1.2, 1.0]).unwrap();
        s.advance(&f, &bounds, &Tolerances::default(), 1000);
        assert!(
            (s.x[0] - 1.0).abs() < 1e-5 && (s.x[1] - 1.0).abs() < 1e-5,
            "{:?}",
            s.x
        );
    }

    #[test]
    fn respects_active_bound() {
        // min (x-3)^2 + (y+1)^2 on [0,2] x [0,2] is at (2, 0).
        let f = |x: &[f64]| {
            Some((
                (x[0] - 3.0).powi(2) + (x[1] + 1.0).powi(2),
                vec![2.0 * (x[0] - 3.0), 2.0 * (x[1] + 1.0)],
            ))
        };
        let bounds = Bounds {
            lo: vec![0.0, 0.0],
            hi: vec![2.0, 2.0],
        };
        let mut s = MinimizerState::start(&f, &bounds, vec![1.0, 1.0]).unwrap();
        s.advance(&f, &bounds, &Tolerances::default(), 100);
        assert!(
            (s.x[0] - 2.0).abs() < 1e-12 && s.x[1].abs() < 1e-12,
            "{:?}",
            s.x
        );
    }

    #[test]
    fn failing_region_is_stepped_around() {
        // Undefined for x > 1.5; the minimum of (x-1)^2 is inside.
        let f = |x: &[f64]| {
            if x[0] > 1.5 {
                None
            } else {
                Some(((x[0] - 1.0).powi(2), vec![2.0 * (x[0] - 1.0)]))
            }
        };
        let bounds = Bounds {
            lo: vec![-10.0],
            hi: vec![10.0],
        };
        let mut s = MinimizerState::start(&f, &bounds, vec![-8.0]).unwrap();
        s.advance(&f, &bounds, &Tolerances::default(), 100);
        assert!((s.x[0] - 1.0).abs() < 1e-6, "{:?}", s.x);
    }
}

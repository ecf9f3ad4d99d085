//! Runtime choice of instruction set for the query path's loops.
//!
//! The crate is built for the baseline x86-64 (SSE2) so one binary runs on
//! any machine; the loops of a query (kernel exponentials, dot products)
//! are plain Rust that the compiler vectorises, and [`vectorized`]
//! compiles them a second time for AVX2 with fused multiply-add and picks
//! that copy when the CPU has it. The two copies agree to rounding (a
//! fused multiply-add rounds once where the baseline rounds twice).

/// `a * b + c`, as the instruction set at hand does it best.
pub trait MulAdd {
    /// `a * b + c`.
    fn mul_add(a: f64, b: f64, c: f64) -> f64;
}

/// One rounding, by the FMA instruction (AVX2 machines, and aarch64).
pub struct Fused;

impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
}

/// A multiplication and an addition, for machines without FMA (where
/// `f64::mul_add` would be a slow software routine).
pub struct Unfused;

impl MulAdd for Unfused {
    #[inline(always)]
    fn mul_add(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
}

/// A computation to run with the best instruction set: `run` is
/// `#[inline(always)]`, and so is everything it calls in its loops, so
/// that the whole body is compiled into the dispatched copy. Scalar
/// multiply-adds go through `M`, vector arithmetic through `simd`.
pub trait Vectorizable {
    /// What it returns.
    type Output;
    /// The computation.
    fn run<M: MulAdd, S: pulp::Simd>(self, simd: S) -> Self::Output;
}

/// Runs `body` with the widest vector instructions this CPU supports.
#[inline(always)]
pub fn vectorized<B: Vectorizable>(body: B) -> B::Output {
    #[cfg(target_arch = "x86_64")]
    {
        struct OnV3<B>(B);
        impl<B: Vectorizable> pulp::WithSimd for OnV3<B> {
            type Output = B::Output;
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, simd: S) -> B::Output {
                self.0.run::<Fused, S>(simd)
            }
        }
        if let Some(simd) = pulp::x86::V3::try_new() {
            return pulp::Simd::vectorize(simd, OnV3(body));
        }
    }
    body.run::<Unfused, pulp::Scalar>(pulp::Scalar)
}

/// `a . b` in four vector accumulators (`S::f64s` lanes each), then the
/// tail; the order of the sums is fixed for a given `S`.
#[inline(always)]
pub fn dot<M: MulAdd, S: pulp::Simd>(simd: S, a: &[f64], b: &[f64]) -> f64 {
    let (a_head, a_tail) = S::as_simd_f64s(a);
    let (b_head, b_tail) = S::as_simd_f64s(&b[..a.len()]);
    let zero = simd.splat_f64s(0.0);
    let mut acc = [zero; 4];
    let (a4, a_rest) = a_head.split_at(a_head.len() - a_head.len() % 4);
    let (b4, b_rest) = b_head.split_at(a4.len());
    for (x, y) in a4.chunks_exact(4).zip(b4.chunks_exact(4)) {
        for k in 0..4 {
            acc[k] = simd.mul_add_e_f64s(x[k], y[k], acc[k]);
        }
    }
    for (x, y) in a_rest.iter().zip(b_rest) {
        acc[0] = simd.mul_add_e_f64s(*x, *y, acc[0]);
    }
    let sum = simd.add_f64s(simd.add_f64s(acc[0], acc[1]), simd.add_f64s(acc[2], acc[3]));
    let tail = a_tail
        .iter()
        .zip(b_tail)
        .fold(0.0, |t, (x, y)| M::mul_add(*x, *y, t));
    simd.reduce_sum_f64s(sum) + tail
}

/// [`dot`] of four rows with the same `v`: each entry of `v` loaded once
/// for the four, one vector accumulator per row.
#[inline(always)]
pub fn dot4<M: MulAdd, S: pulp::Simd>(simd: S, rows: [&[f64]; 4], v: &[f64]) -> [f64; 4] {
    let (v_head, v_tail) = S::as_simd_f64s(v);
    let heads = rows.map(|r| S::as_simd_f64s(&r[..v.len()]));
    let zero = simd.splat_f64s(0.0);
    let mut acc = [zero; 4];
    let chunks = v_head
        .iter()
        .zip(heads[0].0)
        .zip(heads[1].0)
        .zip(heads[2].0)
        .zip(heads[3].0);
    for ((((x, a), b), c), d) in chunks {
        acc[0] = simd.mul_add_e_f64s(*a, *x, acc[0]);
        acc[1] = simd.mul_add_e_f64s(*b, *x, acc[1]);
        acc[2] = simd.mul_add_e_f64s(*c, *x, acc[2]);
        acc[3] = simd.mul_add_e_f64s(*d, *x, acc[3]);
    }
    let mut out = [0.0; 4];
    for ((o, acc), (_, tail)) in out.iter_mut().zip(acc).zip(heads) {
        let t = tail
            .iter()
            .zip(v_tail)
            .fold(0.0, |t, (x, y)| M::mul_add(*x, *y, t));
        *o = simd.reduce_sum_f64s(acc) + t;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Dots<'a>(&'a [Vec<f64>], &'a [f64]);

    impl Vectorizable for Dots<'_> {
        type Output = (Vec<f64>, [f64; 4]);
        #[inline(always)]
        fn run<M: MulAdd, S: pulp::Simd>(self, simd: S) -> Self::Output {
            let rows = [
                &self.0[0][..],
                &self.0[1][..],
                &self.0[2][..],
                &self.0[3][..],
            ];
            let single = self
                .0
                .iter()
                .map(|r| dot::<M, S>(simd, r, self.1))
                .collect();
            (single, dot4::<M, S>(simd, rows, self.1))
        }
    }

    /// Every length from 0 to 40 (whole vectors, tails, four-vector
    /// blocks): dot and dot4 equal the plain sum to rounding, and the
    /// dispatched copy equals the scalar one to rounding.
    #[test]
    fn dots_equal_the_plain_sum_on_every_path() {
        for n in 0..=40 {
            let v: Vec<f64> = (0..n).map(|i| 0.25 + 0.5 * i as f64).collect();
            let rows: Vec<Vec<f64>> = (0..4)
                .map(|q| (0..n).map(|i| 1.0 / (1.0 + (i + 3 * q) as f64)).collect())
                .collect();
            let want: Vec<f64> = rows
                .iter()
                .map(|r| r.iter().zip(&v).map(|(a, b)| a * b).sum())
                .collect();
            let (single, four) = vectorized(Dots(&rows, &v));
            let (scalar, _) = Dots(&rows, &v).run::<Unfused, pulp::Scalar>(pulp::Scalar);
            for q in 0..4 {
                let tol = 1e-13 * want[q].abs().max(1.0);
                assert!((single[q] - want[q]).abs() < tol, "n {n} row {q}");
                assert!((four[q] - want[q]).abs() < tol, "n {n} row {q}");
                assert!((scalar[q] - want[q]).abs() < tol, "n {n} row {q}");
            }
        }
    }
}

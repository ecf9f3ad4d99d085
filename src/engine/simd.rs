//! Runtime choice of instruction set for the query path's loops.
//!
//! The crate is built for the baseline x86-64 (SSE2) so one binary runs on
//! any machine; the loops of a query (kernel exponentials, dot products,
//! triangular solves) are plain Rust that the compiler vectorises, and
//! [`vectorized`] compiles them a second time for AVX2 and picks that copy
//! when the CPU has it. The arithmetic is the same on both (no fused
//! multiply-add is introduced), so results do not depend on the machine.

/// Runs `f` with the widest vector instructions this CPU supports. Code
/// gets them only where it is inlined into the dispatched copy: `f` is an
/// `#[inline(always)]` closure and the helpers it calls are too.
#[inline(always)]
pub fn vectorized<R>(f: impl FnOnce() -> R) -> R {
    struct Body<F>(F);
    impl<R, F: FnOnce() -> R> pulp::WithSimd for Body<F> {
        type Output = R;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _: S) -> R {
            (self.0)()
        }
    }
    pulp::Arch::new().dispatch(Body(f))
}

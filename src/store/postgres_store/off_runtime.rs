//! Running a blocking database call from wherever the store is called.
//! The synchronous client drives each query on a runtime of its own, which
//! tokio forbids inside an async task; the service calls the store from
//! blocking threads, but a periodic check or a test may call it from a
//! task. [`run`] moves such a call off the async worker: with
//! `block_in_place` on a multi-thread runtime (the worker's other tasks go
//! to another thread meanwhile), on a scoped thread of its own on a
//! current-thread runtime, directly anywhere else.

use tokio::runtime::{Handle, RuntimeFlavor};

/// `call`'s result, run where it may block.
pub fn run<T: Send>(call: impl FnOnce() -> T + Send) -> T {
    match Handle::try_current() {
        Err(_) => call(),
        Ok(h) if h.runtime_flavor() == RuntimeFlavor::MultiThread => {
            tokio::task::block_in_place(call)
        }
        Ok(_) => std::thread::scope(|s| {
            s.spawn(call)
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
        }),
    }
}

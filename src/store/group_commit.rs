//! Group commit: callers that want their writes durable at the same time
//! share one flush. Each caller takes a ticket after its writes; a flush
//! that starts after a ticket was taken covers that ticket's writes. One
//! caller at a time (the leader) flushes, for every ticket taken so far;
//! the others wait for it and return as soon as a flush covered them, or
//! lead the next one.

use std::sync::{Condvar, Mutex, PoisonError};

#[derive(Debug, Default)]
struct State {
    /// Tickets taken.
    taken: u64,
    /// Every ticket up to this one is durable.
    durable: u64,
    /// A flush is running.
    flushing: bool,
}

/// Shared flushes for one store.
#[derive(Debug, Default)]
pub struct GroupCommit {
    state: Mutex<State>,
    changed: Condvar,
}

impl GroupCommit {
    /// Makes the caller's writes (all made before this call) durable by
    /// `flush`, run by this caller or shared with concurrent ones. A failed
    /// flush fails its leader; the waiters it covered try again themselves.
    pub fn durable<E>(&self, flush: impl Fn() -> Result<(), E>) -> Result<(), E> {
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        state.taken += 1;
        let ticket = state.taken;
        loop {
            if state.durable >= ticket {
                return Ok(());
            }
            if !state.flushing {
                state.flushing = true;
                let covers = state.taken;
                drop(state);
                let result = flush();
                state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
                state.flushing = false;
                if result.is_ok() {
                    state.durable = state.durable.max(covers);
                }
                self.changed.notify_all();
                result?;
                continue;
            }
            state = self
                .changed
                .wait(state)
                .unwrap_or_else(PoisonError::into_inner);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::time::Duration;

    /// Sixteen writers at once: each returns only after a flush that began
    /// after its write, and they share far fewer flushes than writes.
    #[test]
    fn concurrent_callers_share_flushes_and_each_is_covered() {
        let group = Arc::new(GroupCommit::default());
        let written = Arc::new(AtomicU64::new(0));
        let flushed = Arc::new(AtomicU64::new(0));
        let flushes = Arc::new(AtomicU64::new(0));
        let handles: Vec<_> = (0..16)
            .map(|_| {
                let (group, written, flushed, flushes) = (
                    group.clone(),
                    written.clone(),
                    flushed.clone(),
                    flushes.clone(),
                );
                std::thread::spawn(move || {
                    for _ in 0..20 {
                        let mine = written.fetch_add(1, Ordering::SeqCst) + 1;
                        group
                            .durable(|| {
                                // What a flush covers: every write before it.
                                let upto = written.load(Ordering::SeqCst);
                                std::thread::sleep(Duration::from_millis(2));
                                flushed.fetch_max(upto, Ordering::SeqCst);
                                flushes.fetch_add(1, Ordering::SeqCst);
                                Ok::<(), ()>(())
                            })
                            .unwrap();
                        assert!(
                            flushed.load(Ordering::SeqCst) >= mine,
                            "write {mine} acknowledged unflushed"
                        );
                    }
                })
            })
            .collect();
        for h in handles {
            h.join().unwrap();
        }
        let flushes = flushes.load(Ordering::SeqCst);
        assert!(flushes < 320 / 2, "{flushes} flushes for 320 writes");
    }

    #[test]
    fn a_failed_flush_fails_its_caller_and_the_next_one_retries() {
        let group = GroupCommit::default();
        assert_eq!(group.durable(|| Err("disk")), Err("disk"));
        assert_eq!(group.durable(|| Ok::<(), &str>(())), Ok(()));
    }
}

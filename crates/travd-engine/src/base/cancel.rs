//! Stopping long engine work early: a caller raises a [`Cancel`] (a mission
//! deleted while it trains, say) and the work in its scope ends at its next
//! check with [`EngineError::Cancelled`] instead of running to the end.
//!
//! The flag is the calling thread's, like the thread budget of
//! [`super::parallel`], and [`super::parallel::parallel_map`] hands it to
//! its workers, so a search needs no extra parameter at every level.

use std::cell::RefCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use super::error::{EngineError, Result};

/// A flag that stops the engine work run under it ([`Cancel::run`]).
#[derive(Debug, Clone, Default)]
pub struct Cancel(Arc<AtomicBool>);

thread_local! {
    /// The flag of the work this thread runs, if any.
    static CURRENT: RefCell<Option<Cancel>> = const { RefCell::new(None) };
}

impl Cancel {
    /// A flag not raised yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Raises the flag: work under it stops at its next check.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// Whether the flag is raised.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// Whether `other` is this flag (not merely one in the same state).
    pub fn is(&self, other: &Cancel) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }

    /// Runs `work` on this thread under this flag (and the flag it ran
    /// under before, once it returns).
    pub fn run<R>(&self, work: impl FnOnce() -> R) -> R {
        let before = CURRENT.with(|c| c.replace(Some(self.clone())));
        // Restored on unwind too, so a panic does not leave the flag set.
        struct Restore(Option<Cancel>);
        impl Drop for Restore {
            fn drop(&mut self) {
                let before = self.0.take();
                CURRENT.with(|c| *c.borrow_mut() = before);
            }
        }
        let _restore = Restore(before);
        work()
    }
}

/// The flag this thread's work runs under.
pub(crate) fn current() -> Option<Cancel> {
    CURRENT.with(|c| c.borrow().clone())
}

/// `Err(Cancelled)` once this thread's flag is raised: the checkpoints of
/// long work (each CV system, each fit restart).
pub fn check() -> Result<()> {
    let raised = CURRENT.with(|c| c.borrow().as_ref().is_some_and(Cancel::is_cancelled));
    if raised {
        Err(EngineError::Cancelled)
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::parallel::parallel_map;

    #[test]
    fn work_under_a_raised_flag_stops_at_its_checks_and_others_do_not() {
        assert_eq!(check(), Ok(()), "no flag: never cancelled");
        let cancel = Cancel::new();
        assert_eq!(cancel.run(check), Ok(()));
        cancel.cancel();
        assert_eq!(cancel.run(check), Err(EngineError::Cancelled));
        assert_eq!(check(), Ok(()), "the flag ends with its work");
        let other = Cancel::new();
        assert_eq!(other.run(check), Ok(()), "flags are independent");
    }

    #[test]
    fn parallel_workers_see_their_callers_flag() {
        let cancel = Cancel::new();
        cancel.cancel();
        let checked = cancel.run(|| parallel_map((0..8).collect(), 4, |_: i32| check()));
        assert!(
            checked.iter().all(|c| *c == Err(EngineError::Cancelled)),
            "{checked:?}"
        );
        let free = parallel_map((0..8).collect(), 4, |_: i32| check());
        assert!(free.iter().all(Result::is_ok));
    }
}

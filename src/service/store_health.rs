//! Whether the store answers, as the service last saw it. A background
//! probe keeps it current (every [`PROBE_EVERY`]), so readiness and gRPC
//! health answer at once from here instead of waiting on a database that
//! is gone or a disk that is full.

use std::time::Duration;

use tokio::sync::watch;

use crate::store::{StoreError, StoreResult};

/// How often the store is probed: readiness turns within this (plus the
/// store timeout) of the database going away or coming back.
pub const PROBE_EVERY: Duration = Duration::from_millis(500);

/// The store's condition.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum StoreCondition {
    /// It answers and takes writes.
    #[default]
    Ready,
    /// It does not answer: writes and whatever is not in memory fail with
    /// 503; traffic belongs on another replica.
    Unreachable(String),
    /// It answers but its disk is full: writes fail, reads are served.
    Full(String),
}

impl StoreCondition {
    /// Whether requests should come here (a full disk still serves reads).
    pub fn serving(&self) -> bool {
        !matches!(self, Self::Unreachable(_))
    }

    /// The reason when not [`StoreCondition::Ready`]: the database's own
    /// words, for operators.
    pub fn reason(&self) -> Option<&str> {
        match self {
            Self::Ready => None,
            Self::Unreachable(why) | Self::Full(why) => Some(why),
        }
    }

    /// A short name for logs, metrics and `/readyz`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Ready => "ready",
            Self::Unreachable(_) => "unreachable",
            Self::Full(_) => "full",
        }
    }
}

/// The store's last known condition, watched.
#[derive(Debug)]
pub struct StoreHealth {
    condition: watch::Sender<StoreCondition>,
}

impl Default for StoreHealth {
    fn default() -> Self {
        Self {
            condition: watch::Sender::new(StoreCondition::Ready),
        }
    }
}

impl StoreHealth {
    /// The condition now.
    pub fn condition(&self) -> StoreCondition {
        self.condition.borrow().clone()
    }

    /// Tells of every change from now on.
    pub fn watch(&self) -> watch::Receiver<StoreCondition> {
        self.condition.subscribe()
    }

    /// Takes in a probe's answer: the store answers and takes writes, it
    /// answers but its disk is full, or it cannot be reached.
    pub fn probed(&self, answer: &StoreResult<()>) {
        self.set(|_| match answer {
            Ok(()) => StoreCondition::Ready,
            Err(StoreError::Full(why)) => StoreCondition::Full(why.clone()),
            Err(e) => StoreCondition::Unreachable(e.to_string()),
        });
    }

    fn set(&self, next: impl FnOnce(&StoreCondition) -> StoreCondition) {
        self.condition.send_if_modified(|condition| {
            let changed = next(condition);
            if changed == *condition {
                return false;
            }
            match &changed {
                StoreCondition::Ready => tracing::info!("the store answers again"),
                StoreCondition::Unreachable(why) => {
                    tracing::error!(reason = %why, "the store cannot be reached: writes answer 503")
                }
                StoreCondition::Full(why) => {
                    tracing::error!(reason = %why, "the store's disk is full: writes are refused")
                }
            }
            for state in ["ready", "unreachable", "full"] {
                metrics::gauge!("travd_store_condition", "condition" => state)
                    .set(f64::from(u8::from(changed.name() == state)));
            }
            *condition = changed;
            true
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_last_probe_says_whether_the_store_serves_and_takes_writes() {
        let health = StoreHealth::default();
        let seen = health.watch();
        assert_eq!(health.condition(), StoreCondition::Ready);
        health.probed(&Err(StoreError::Unavailable("connection refused".into())));
        assert!(seen.has_changed().unwrap());
        let down = health.condition();
        assert!(!down.serving());
        assert_eq!(
            down.reason(),
            Some("the store cannot be reached: connection refused")
        );
        health.probed(&Ok(()));
        assert_eq!(health.condition(), StoreCondition::Ready);
        health.probed(&Err(StoreError::Full("no space left on device".into())));
        let full = health.condition();
        assert_eq!(full.name(), "full");
        assert!(full.serving(), "a full disk still serves reads");
        health.probed(&Ok(()));
        assert_eq!(health.condition(), StoreCondition::Ready);
    }
}

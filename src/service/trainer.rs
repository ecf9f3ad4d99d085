//! The background retrainer: many "new data" nudges for a mission coalesce
//! into one retrain; one mission trains at a time on a blocking thread, and
//! shutdown stops it between missions.

use std::collections::BTreeSet;
use std::sync::Arc;

use tokio::sync::{mpsc, watch};

use super::Service;

/// Where nudges go.
#[derive(Clone)]
pub struct TrainerHandle {
    tx: mpsc::UnboundedSender<String>,
}

impl TrainerHandle {
    /// A handle and the receiver the worker drains.
    pub fn channel() -> (Self, mpsc::UnboundedReceiver<String>) {
        let (tx, rx) = mpsc::unbounded_channel();
        (Self { tx }, rx)
    }

    /// Asks for `mission` to be retrained (coalesced with pending asks).
    pub fn nudge(&self, mission: &str) {
        // A closed channel means we are shutting down: nothing to do.
        let _ = self.tx.send(mission.to_string());
    }
}

/// Runs until `shutdown` turns true or every handle is dropped.
pub async fn run(
    service: Arc<Service>,
    mut rx: mpsc::UnboundedReceiver<String>,
    mut shutdown: watch::Receiver<bool>,
) {
    loop {
        let first = tokio::select! {
            m = rx.recv() => match m { Some(m) => m, None => return },
            _ = shutdown.changed() => return,
        };
        let mut pending: BTreeSet<String> = BTreeSet::from([first]);
        while let Ok(m) = rx.try_recv() {
            pending.insert(m);
        }
        for mission in pending {
            if *shutdown.borrow() {
                return;
            }
            let svc = service.clone();
            let started = std::time::Instant::now();
            let outcome =
                tokio::task::spawn_blocking(move || svc.retrain_mission(&mission).map(|_| mission))
                    .await;
            match outcome {
                Ok(Ok(m)) => tracing::debug!(
                    mission = m,
                    seconds = started.elapsed().as_secs_f64(),
                    "retrained"
                ),
                Ok(Err(e)) => tracing::warn!(error = %e, "retraining failed"),
                Err(e) => tracing::error!(error = %e, "retraining task panicked"),
            }
        }
    }
}

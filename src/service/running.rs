//! The retrains running now, by mission, so that deleting a mission stops
//! its retrain at the engine's next checkpoint instead of letting it run to
//! an end nobody reads.

use std::sync::Mutex;

use travd_engine::base::cancel::Cancel;

/// Each running retrain's mission and flag.
#[derive(Default)]
pub(super) struct RunningTrainings(Mutex<Vec<(String, Cancel)>>);

/// A retrain in the set while it lives; one whose mission was deleted
/// meanwhile is counted as stopped when it ends, wherever it was.
pub(super) struct Running<'a> {
    set: &'a RunningTrainings,
    mission: String,
    /// The flag its engine work runs under.
    pub cancel: Cancel,
}

impl RunningTrainings {
    fn entries(&self) -> std::sync::MutexGuard<'_, Vec<(String, Cancel)>> {
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Adds a retrain of `mission` until the returned guard drops.
    pub(super) fn start(&self, mission: &str) -> Running<'_> {
        let cancel = Cancel::new();
        let mut entries = self.entries();
        entries.push((mission.to_string(), cancel.clone()));
        metrics::gauge!("travd_mission_retrains_running").set(entries.len() as f64);
        drop(entries);
        Running {
            set: self,
            mission: mission.to_string(),
            cancel,
        }
    }

    /// Stops every running retrain of `mission`; how many there were.
    pub(super) fn cancel_mission(&self, mission: &str) -> usize {
        let entries = self.entries();
        let of_mission: Vec<&Cancel> = entries
            .iter()
            .filter(|(m, _)| m == mission)
            .map(|(_, c)| c)
            .collect();
        of_mission.iter().for_each(|c| c.cancel());
        of_mission.len()
    }
}

impl Drop for Running<'_> {
    fn drop(&mut self) {
        let mut entries = self.set.entries();
        entries.retain(|(_, c)| !c.is(&self.cancel));
        metrics::gauge!("travd_mission_retrains_running").set(entries.len() as f64);
        drop(entries);
        if self.cancel.is_cancelled() {
            tracing::info!(
                mission = self.mission,
                "training stopped: the mission was deleted"
            );
            metrics::counter!("travd_training_cancelled_total").increment(1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mission_s_retrains_are_cancelled_and_only_while_they_run() {
        let running = RunningTrainings::default();
        let a1 = running.start("a");
        let a2 = running.start("a");
        let b = running.start("b");
        assert_eq!(running.cancel_mission("a"), 2);
        assert!(a1.cancel.is_cancelled() && a2.cancel.is_cancelled());
        assert!(!b.cancel.is_cancelled(), "another mission's goes on");
        drop((a1, a2));
        assert_eq!(running.cancel_mission("a"), 0, "ended retrains leave");
        assert_eq!(running.cancel_mission("b"), 1);
    }
}

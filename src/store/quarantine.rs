//! Records that did not decode, held by tree and key: skipped by every
//! listing, reported by `/readyz`, counted in a metric. Shared by every
//! backend, so a corrupt record is reported the same way whatever holds it.

use std::collections::BTreeMap;
use std::sync::{Mutex, PoisonError};

use super::Quarantined;

/// The quarantined records of one open store.
#[derive(Debug, Default)]
pub struct Quarantine {
    held: Mutex<BTreeMap<(&'static str, String), String>>,
}

impl Quarantine {
    /// Holds the record `tree`/`key`, logging it the first time.
    pub fn hold(&self, tree: &'static str, key: &str, reason: &str) {
        let mut held = self.held.lock().unwrap_or_else(PoisonError::into_inner);
        if held
            .insert((tree, key.to_string()), reason.to_string())
            .is_none()
        {
            tracing::error!(
                tree,
                key,
                reason,
                "a stored record does not decode; it is quarantined and everything else is served"
            );
        }
        metrics::gauge!("travd_store_quarantined_records").set(held.len() as f64);
    }

    /// A record rewritten whole is no longer in quarantine.
    pub fn release(&self, tree: &'static str, key: &str) {
        let mut held = self.held.lock().unwrap_or_else(PoisonError::into_inner);
        if held.remove(&(tree, key.to_string())).is_some() {
            metrics::gauge!("travd_store_quarantined_records").set(held.len() as f64);
        }
    }

    /// A deleted mission's records (its own and its models') are no
    /// longer in quarantine.
    pub fn release_mission(&self, id: &str) {
        self.release("missions", id);
        for index in crate::samples::Index::ALL {
            self.release("mission_models", &super::keys::model_key(id, index));
        }
    }

    /// Every quarantined record.
    pub fn records(&self) -> Vec<Quarantined> {
        self.held
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .iter()
            .map(|((tree, key), reason)| Quarantined {
                tree,
                key: key.clone(),
                reason: reason.clone(),
            })
            .collect()
    }
}

//! Reference GPRs of the source library: fitted once per domain data
//! version and shared by every mission. Each (domain, index) has a fit lock,
//! so a domain refit and a mission that needs the same reference never fit
//! it twice, and a status that the API shows while a refit is on its way.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use crate::samples::{Feature, Index};
use travd_engine::gp::exact::GpModel;

use super::models::ModelStatus;

/// A fitted reference GPR and the data version it was fitted on.
#[derive(Clone)]
pub struct Reference {
    /// The conditioned GP.
    pub model: Arc<GpModel>,
    /// Domain data version of its training set.
    pub data_version: u64,
    /// When it was fitted (seconds since the Unix epoch).
    pub fitted_at: f64,
}

/// What is known of one (domain, index).
#[derive(Clone)]
pub struct ReferenceState {
    /// The last fitted model, possibly of an older data version.
    pub ready: Option<Reference>,
    /// Where the current data version's fit is.
    pub status: ModelStatus,
    /// Why the last fit failed.
    pub error: Option<String>,
}

type Key = (String, Index);

/// A reference on other inputs than pitch alone: (domain, index, inputs).
type FeatureKey = (String, Index, Vec<Feature>);

/// The cache.
#[derive(Default)]
pub struct ReferenceCache {
    states: Mutex<HashMap<Key, ReferenceState>>,
    fit_locks: Mutex<HashMap<Key, Arc<Mutex<()>>>>,
    /// References of missions that model roll or roughness: fitted when a
    /// mission first trains on them, kept in memory only (a restart refits
    /// them), the newest data version per key.
    on_features: Mutex<HashMap<FeatureKey, Reference>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

fn key(domain: &str, index: Index) -> Key {
    (domain.to_string(), index)
}

impl ReferenceCache {
    /// The model fitted on `data_version`, if there is one.
    pub fn current(&self, domain: &str, index: Index, data_version: u64) -> Option<Reference> {
        lock(&self.states)
            .get(&key(domain, index))
            .and_then(|s| s.ready.clone())
            .filter(|r| r.data_version == data_version)
    }

    /// Everything known of (domain, index), if anything.
    pub fn state(&self, domain: &str, index: Index) -> Option<ReferenceState> {
        lock(&self.states).get(&key(domain, index)).cloned()
    }

    /// The lock that serialises fits of (domain, index).
    pub fn fit_lock(&self, domain: &str, index: Index) -> Arc<Mutex<()>> {
        lock(&self.fit_locks)
            .entry(key(domain, index))
            .or_default()
            .clone()
    }

    /// Records a fitted model, unless a newer one is already there.
    pub fn set_ready(&self, domain: &str, index: Index, reference: Reference) {
        let mut states = lock(&self.states);
        let state = states.entry(key(domain, index)).or_insert(ReferenceState {
            ready: None,
            status: ModelStatus::Ready,
            error: None,
        });
        if state
            .ready
            .as_ref()
            .is_none_or(|r| r.data_version <= reference.data_version)
        {
            state.ready = Some(reference);
            state.status = ModelStatus::Ready;
            state.error = None;
        }
    }

    /// Records the status of the current data version's fit, keeping the
    /// last fitted model readable.
    pub fn set_status(
        &self,
        domain: &str,
        index: Index,
        status: ModelStatus,
        error: Option<String>,
    ) {
        let mut states = lock(&self.states);
        let state = states.entry(key(domain, index)).or_insert(ReferenceState {
            ready: None,
            status,
            error: None,
        });
        state.status = status;
        state.error = error;
    }

    /// Forgets a deleted domain.
    pub fn forget(&self, domain: &str) {
        lock(&self.states).retain(|(d, _), _| d != domain);
        lock(&self.fit_locks).retain(|(d, _), _| d != domain);
        lock(&self.on_features).retain(|(d, _, _), _| d != domain);
    }

    /// The reference on `features` fitted on `data_version`, if any.
    pub fn current_on(
        &self,
        domain: &str,
        index: Index,
        features: &[Feature],
        data_version: u64,
    ) -> Option<Reference> {
        lock(&self.on_features)
            .get(&(domain.to_string(), index, features.to_vec()))
            .filter(|r| r.data_version == data_version)
            .cloned()
    }

    /// Keeps a reference on `features`, unless a newer one is kept.
    pub fn set_on(&self, domain: &str, index: Index, features: &[Feature], reference: Reference) {
        let mut map = lock(&self.on_features);
        let entry = map.entry((domain.to_string(), index, features.to_vec()));
        match entry {
            std::collections::hash_map::Entry::Occupied(mut e) => {
                if e.get().data_version <= reference.data_version {
                    e.insert(reference);
                }
            }
            std::collections::hash_map::Entry::Vacant(e) => {
                e.insert(reference);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use travd_engine::base::data::{Dataset, Normalization};
    use travd_engine::kernels::kernel::Kernel;
    use travd_engine::kernels::kernel::KernelKind;

    fn reference(version: u64) -> Reference {
        let data = Dataset::new(&[vec![0.0], vec![1.0]], &[0.0, 1.0]).unwrap();
        let kernel = Kernel::from_log_params(KernelKind::SquaredExponential, 1, &[0.0, 0.0]);
        let model = GpModel::new(
            data,
            kernel,
            0.1,
            Normalization {
                mean: 0.5,
                std: 0.5,
            },
        )
        .unwrap();
        Reference {
            model: Arc::new(model),
            data_version: version,
            fitted_at: 0.0,
        }
    }

    #[test]
    fn only_the_current_version_is_current_and_older_fits_never_replace_newer() {
        let cache = ReferenceCache::default();
        cache.set_ready("a", Index::Slip, reference(5));
        assert!(cache.current("a", Index::Slip, 5).is_some());
        assert!(cache.current("a", Index::Slip, 6).is_none());
        assert!(cache.current("a", Index::Power, 5).is_none());
        // A fit that started before a change finishes after the newer one.
        cache.set_ready("a", Index::Slip, reference(7));
        cache.set_ready("a", Index::Slip, reference(6));
        assert!(cache.current("a", Index::Slip, 7).is_some());
        cache.set_status("a", Index::Slip, ModelStatus::Training, None);
        let state = cache.state("a", Index::Slip).unwrap();
        assert_eq!(state.status, ModelStatus::Training);
        assert_eq!(
            state.ready.map(|r| r.data_version),
            Some(7),
            "the last fit stays readable"
        );
        cache.forget("a");
        assert!(cache.state("a", Index::Slip).is_none());
    }
}

//! Reference GPRs of the source library, fitted once per domain and data
//! version and shared by every mission. A change to a domain bumps its
//! generation, so a fit that was running during the change is not cached.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError};

use crate::engine::gpr::GpModel;
use crate::samples::Index;

#[derive(Default)]
struct CacheState {
    generation: HashMap<String, u64>,
    models: HashMap<(String, Index), (u64, Arc<GpModel>)>,
}

/// The cache.
#[derive(Default)]
pub struct ReferenceCache {
    state: Mutex<CacheState>,
}

impl ReferenceCache {
    fn lock(&self) -> std::sync::MutexGuard<'_, CacheState> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The current data generation of `domain`.
    pub fn generation(&self, domain: &str) -> u64 {
        self.lock().generation.get(domain).copied().unwrap_or(0)
    }

    /// The cached model, if it is of the current generation.
    pub fn get(&self, domain: &str, index: Index) -> Option<Arc<GpModel>> {
        let state = self.lock();
        let current = state.generation.get(domain).copied().unwrap_or(0);
        match state.models.get(&(domain.to_string(), index)) {
            Some((g, m)) if *g == current => Some(m.clone()),
            _ => None,
        }
    }

    /// Caches a model fitted on data of `generation`, unless the domain has
    /// changed since.
    pub fn insert(&self, domain: &str, index: Index, generation: u64, model: Arc<GpModel>) {
        let mut state = self.lock();
        if state.generation.get(domain).copied().unwrap_or(0) == generation {
            state
                .models
                .insert((domain.to_string(), index), (generation, model));
        }
    }

    /// Forgets a domain's models: its data changed.
    pub fn invalidate(&self, domain: &str) {
        let mut state = self.lock();
        *state.generation.entry(domain.to_string()).or_insert(0) += 1;
        state.models.retain(|(d, _), _| d != domain);
    }
}

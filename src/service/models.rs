//! Learned mission models: one slot per (mission, index) holding the current
//! version behind an `Arc`. Training builds the new version off to the side
//! and swaps it in whole, so readers never wait for training and never see a
//! half-built model.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, PoisonError, RwLock};

use serde::{Deserialize, Serialize};

use crate::domain::VersionInfo;
use crate::samples::Index;
use travd_engine::export::ModelExport;
use travd_engine::mixture::mstgpr::MsTgpr;

/// Where a model is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ModelStatus {
    /// A version is being trained (the previous one, if any, still answers).
    Training,
    /// The current version answers queries.
    Ready,
    /// The last training failed; see the error.
    Failed,
    /// Not enough target samples to learn from yet.
    InsufficientData,
}

impl ModelStatus {
    /// The name the APIs use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Training => "training",
            Self::Ready => "ready",
            Self::Failed => "failed",
            Self::InsufficientData => "insufficient_data",
        }
    }
}

/// One version of a mission model.
#[derive(Debug, Clone)]
pub struct ModelState {
    /// Increases by one per training run that produced a model.
    pub version: u64,
    /// Status.
    pub status: ModelStatus,
    /// Target samples the current model was trained on.
    pub trained_on: usize,
    /// Why the last run failed or could not train.
    pub error: Option<String>,
    /// The conditioned model, when there is one.
    pub model: Option<Arc<MsTgpr>>,
    /// Its export, with training data.
    pub export: Option<Arc<ModelExport>>,
    /// When the current model was trained (seconds since the Unix epoch).
    pub trained_at: Option<f64>,
    /// Each source's data version the current model was trained on.
    pub source_versions: BTreeMap<String, u64>,
    /// The versions trained, oldest first (the oldest are dropped past a
    /// limit).
    pub history: Vec<VersionInfo>,
}

impl ModelState {
    /// Before any training.
    pub fn initial() -> Self {
        Self {
            version: 0,
            status: ModelStatus::InsufficientData,
            trained_on: 0,
            error: None,
            model: None,
            export: None,
            trained_at: None,
            source_versions: BTreeMap::new(),
            history: Vec::new(),
        }
    }
}

/// Every mission model, by (mission id, index), with a broadcast of each
/// replacement for watchers.
pub struct ModelRegistry {
    slots: RwLock<HashMap<(String, Index), Arc<ModelState>>>,
    changes: tokio::sync::broadcast::Sender<(String, Index)>,
}

impl Default for ModelRegistry {
    fn default() -> Self {
        // Watchers that fall more than 64 changes behind skip to the latest.
        let (changes, _) = tokio::sync::broadcast::channel(64);
        Self {
            slots: RwLock::new(HashMap::new()),
            changes,
        }
    }
}

impl ModelState {
    /// Whether the served model was learned with `settings` (its export
    /// records the method and lam_th it was learned with).
    pub fn trained_with(&self, settings: &crate::domain::IndexSettings) -> bool {
        self.export.as_ref().is_some_and(|e| {
            e.method == settings.learning.name()
                && e.lambda_threshold == settings.lambda_threshold.get()
        })
    }
}

impl ModelRegistry {
    /// The current state (initial when never trained).
    pub fn get(&self, mission: &str, index: Index) -> Arc<ModelState> {
        self.slots
            .read()
            .unwrap_or_else(PoisonError::into_inner)
            .get(&(mission.to_string(), index))
            .cloned()
            .unwrap_or_else(|| Arc::new(ModelState::initial()))
    }

    /// Replaces the state atomically and tells the watchers.
    pub fn set(&self, mission: &str, index: Index, state: ModelState) {
        self.slots
            .write()
            .unwrap_or_else(PoisonError::into_inner)
            .insert((mission.to_string(), index), Arc::new(state));
        // No watcher is not an error.
        let _ = self.changes.send((mission.to_string(), index));
    }

    /// Drops every model of a deleted mission and tells the watchers
    /// (who then find the mission gone).
    pub fn forget(&self, mission: &str) {
        let mut gone = Vec::new();
        self.slots
            .write()
            .unwrap_or_else(PoisonError::into_inner)
            .retain(|(m, index), _| {
                let forgotten = m == mission;
                if forgotten {
                    gone.push(*index);
                }
                !forgotten
            });
        for index in gone {
            let _ = self.changes.send((mission.to_string(), index));
        }
    }

    /// A receiver of (mission, index) for every replacement from now on.
    pub fn subscribe(&self) -> tokio::sync::broadcast::Receiver<(String, Index)> {
        self.changes.subscribe()
    }

    /// Puts a slot marked training back to ready when the retrain found
    /// nothing new to learn from. Not broadcast: the version is unchanged.
    pub fn settle(&self, mission: &str, index: Index) {
        let mut slots = self.slots.write().unwrap_or_else(PoisonError::into_inner);
        if let Some(slot) = slots.get_mut(&(mission.to_string(), index))
            && slot.status == ModelStatus::Training
            && slot.model.is_some()
        {
            let mut next = (**slot).clone();
            next.status = ModelStatus::Ready;
            next.error = None;
            *slot = Arc::new(next);
        }
    }

    /// Marks a slot as training, keeping its current model readable. Not
    /// broadcast: watchers follow versions, not status flips.
    pub fn mark_training(&self, mission: &str, index: Index) {
        let mut slots = self.slots.write().unwrap_or_else(PoisonError::into_inner);
        let slot = slots
            .entry((mission.to_string(), index))
            .or_insert_with(|| Arc::new(ModelState::initial()));
        if slot.status != ModelStatus::Training {
            let mut next = (**slot).clone();
            next.status = ModelStatus::Training;
            *slot = Arc::new(next);
        }
    }
}

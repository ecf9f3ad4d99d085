//! What changed in a mission, for live views (the dashboard's event
//! stream): samples stored, model versions replaced, the mission deleted.

use serde::Serialize;
use tokio::sync::broadcast;

use crate::samples::Index;

/// One change, as a live view is told of it.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MissionEvent {
    /// A batch of samples was stored; `total` is the mission's count now.
    Samples {
        /// Mission id.
        mission: String,
        /// Samples in the mission after the batch.
        total: usize,
    },
    /// A model of the mission was replaced (a new version, or a failure).
    Model {
        /// Mission id.
        mission: String,
        /// The index whose model changed.
        index: Index,
    },
    /// The mission was deleted: nothing more will come.
    Deleted {
        /// Mission id.
        mission: String,
    },
}

impl MissionEvent {
    /// The mission the event is about.
    pub fn mission(&self) -> &str {
        match self {
            Self::Samples { mission, .. }
            | Self::Model { mission, .. }
            | Self::Deleted { mission } => mission,
        }
    }
}

/// Fan-out of sample events to every live view.
pub struct SampleEvents {
    sender: broadcast::Sender<MissionEvent>,
}

impl Default for SampleEvents {
    fn default() -> Self {
        // A view that falls 256 batches behind skips ahead (it refetches).
        let (sender, _) = broadcast::channel(256);
        Self { sender }
    }
}

impl SampleEvents {
    /// Tells the views; having none is not an error.
    pub fn stored(&self, mission: &str, total: usize) {
        let _ = self.sender.send(MissionEvent::Samples {
            mission: mission.to_string(),
            total,
        });
    }

    /// Tells the views that a mission is gone.
    pub fn deleted(&self, mission: &str) {
        let _ = self.sender.send(MissionEvent::Deleted {
            mission: mission.to_string(),
        });
    }

    /// A receiver of every sample event from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<MissionEvent> {
        self.sender.subscribe()
    }
}

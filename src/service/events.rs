//! What changed in a mission, for live views (the dashboard's event
//! stream): samples stored, model versions replaced, the mission deleted.

use serde::Serialize;
use tokio::sync::broadcast;
use tokio_stream::wrappers::BroadcastStream;
use tokio_stream::wrappers::errors::BroadcastStreamRecvError;
use tokio_stream::{Stream, StreamExt};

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

/// What the sample channel carries: a mission's change, or word that
/// changes may have been missed (another replica's, while this one's
/// store listener reconnected) and every view should read again.
#[derive(Debug, Clone, PartialEq)]
pub enum LiveChange {
    /// One mission's change.
    Event(MissionEvent),
    /// Every view should read its mission again.
    Resync,
}

/// Fan-out of sample events to every live view.
pub struct SampleEvents {
    sender: broadcast::Sender<LiveChange>,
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
        let _ = self.sender.send(LiveChange::Event(MissionEvent::Samples {
            mission: mission.to_string(),
            total,
        }));
    }

    /// Tells the views that a mission is gone.
    pub fn deleted(&self, mission: &str) {
        let _ = self.sender.send(LiveChange::Event(MissionEvent::Deleted {
            mission: mission.to_string(),
        }));
    }

    /// Tells every view to read its mission again.
    pub fn resync(&self) {
        let _ = self.sender.send(LiveChange::Resync);
    }

    /// A receiver of every sample event from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<LiveChange> {
        self.sender.subscribe()
    }
}

/// A live view fell behind and skipped changes, or changes may have been
/// missed elsewhere: it should read the mission's state again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Lagged;

/// One mission's changes from the moment of the watch, ending after its
/// deletion; `Err(Lagged)` where changes were skipped.
pub struct MissionWatch {
    mission: crate::domain::Mission,
    changes: std::pin::Pin<Box<dyn Stream<Item = Result<MissionEvent, Lagged>> + Send>>,
}

impl MissionWatch {
    /// Watches `mission` on both channels, subscribed by the caller before
    /// the mission was read, so no change between is missed.
    pub(super) fn new(
        mission: crate::domain::Mission,
        models: broadcast::Receiver<(String, Index)>,
        samples: broadcast::Receiver<LiveChange>,
    ) -> Self {
        let id = mission.id.to_string();
        let for_samples = id.clone();
        let models = BroadcastStream::new(models).filter_map(move |change| match change {
            Ok((m, index)) if m == id => Some(Ok(MissionEvent::Model { mission: m, index })),
            Ok(_) => None,
            Err(BroadcastStreamRecvError::Lagged(_)) => Some(Err(Lagged)),
        });
        let samples = BroadcastStream::new(samples).filter_map(move |change| match change {
            Ok(LiveChange::Event(e)) if e.mission() == for_samples => Some(Ok(e)),
            Ok(LiveChange::Event(_)) => None,
            Ok(LiveChange::Resync) => Some(Err(Lagged)),
            Err(BroadcastStreamRecvError::Lagged(_)) => Some(Err(Lagged)),
        });
        let mut deleted = false;
        let changes = models.merge(samples).map_while(move |change| {
            if deleted {
                return None;
            }
            deleted = matches!(change, Ok(MissionEvent::Deleted { .. }));
            Some(change)
        });
        Self {
            mission,
            changes: Box::pin(changes),
        }
    }

    /// The mission as it was when the watch began.
    pub fn mission(&self) -> &crate::domain::Mission {
        &self.mission
    }
}

impl Stream for MissionWatch {
    type Item = Result<MissionEvent, Lagged>;

    fn poll_next(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Option<Self::Item>> {
        self.changes.as_mut().poll_next(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A watch sees its own mission's samples, not another's, and a resync
    /// as word to read again; its deletion ends it.
    #[tokio::test]
    async fn a_watch_is_told_to_read_again_on_a_resync() {
        let events = SampleEvents::default();
        let (models, _) = broadcast::channel::<(String, Index)>(8);
        let mission = crate::store::conformance::mission(1, "watched");
        let id = mission.id.to_string();
        let mut watch = MissionWatch::new(mission, models.subscribe(), events.subscribe());
        events.stored("someone-else", 3);
        events.stored(&id, 4);
        events.resync();
        events.deleted(&id);
        events.stored(&id, 5);
        drop(models);
        let mut seen = Vec::new();
        while let Some(change) = watch.next().await {
            seen.push(change);
        }
        assert_eq!(
            seen,
            [
                Ok(MissionEvent::Samples {
                    mission: id.clone(),
                    total: 4
                }),
                Err(Lagged),
                Ok(MissionEvent::Deleted { mission: id }),
            ]
        );
    }
}

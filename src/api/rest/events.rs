//! `GET /v1/missions/{id}/events`: server-sent events of a mission's
//! changes, so a dashboard updates without polling. Each event names what
//! changed; the client reads the new state from the ordinary endpoints.

use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use axum::Extension;
use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};
use tokio::sync::watch;
use tokio_stream::wrappers::errors::BroadcastStreamRecvError;
use tokio_stream::wrappers::{BroadcastStream, WatchStream};
use tokio_stream::{Stream, StreamExt};

use super::blocking;
use super::error::ApiError;
use crate::service::Service;
use crate::service::events::MissionEvent;

/// Tells open event streams the service is stopping.
#[derive(Clone)]
pub struct Shutdown(pub watch::Receiver<bool>);

/// One SSE event: `samples`, `model`, `deleted` (the last), or `resync`
/// after falling behind (the client then refetches everything).
fn sse(event: Result<MissionEvent, BroadcastStreamRecvError>) -> Event {
    match event {
        Ok(e) => {
            let name = match e {
                MissionEvent::Samples { .. } => "samples",
                MissionEvent::Model { .. } => "model",
                MissionEvent::Deleted { .. } => "deleted",
            };
            Event::default()
                .event(name)
                .json_data(&e)
                .unwrap_or_else(|_| Event::default().event("resync"))
        }
        Err(BroadcastStreamRecvError::Lagged(_)) => Event::default().event("resync").data("{}"),
    }
}

/// The stream: `ready` first, then the mission's changes until the client
/// goes, the service stops or the mission is deleted.
#[utoipa::path(get, path = "/v1/missions/{id}/events", tag = "missions",
    operation_id = "missionEvents", security(("bearer" = ["read"])),
    params(("id" = crate::domain::MissionId, Path, description = "Mission id")),
    responses((status = 200, description = "Server-sent events of the mission's changes until the service stops or the mission is deleted (a last `deleted` event); a comment every 15 s keeps the connection open",
        content((super::openapi::MissionEventFrame = "text/event-stream"))),
        super::openapi::Refusals))]
pub async fn mission_events(
    State(s): State<Arc<Service>>,
    Extension(Shutdown(shutdown)): Extension<Shutdown>,
    super::extract::ApiPath(id): super::extract::ApiPath<String>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    // Subscribed before the mission is read: nothing between is missed.
    let models = BroadcastStream::new(s.subscribe_models());
    let samples = BroadcastStream::new(s.subscribe_samples());
    let id = crate::api::parse::mission_id(&id)?;
    let mission = blocking(&s, move |s| s.mission(&id)).await?.id.to_string();
    let (for_models, for_samples) = (mission.clone(), mission.clone());
    let models = models.filter_map(move |change| match change {
        Ok((m, index)) if m == for_models => Some(Ok(MissionEvent::Model { mission: m, index })),
        Ok(_) => None,
        Err(e) => Some(Err(e)),
    });
    let samples = samples.filter(move |e| match e {
        Ok(e) => e.mission() == for_samples,
        Err(_) => true,
    });
    let ready = Event::default()
        .event("ready")
        .data(serde_json::json!({ "mission": mission }).to_string());
    // The stop signal is merged in as an item; the stream ends at it.
    let stop = WatchStream::new(shutdown)
        .filter(|stopping| *stopping)
        .map(|_| None);
    // A deletion is told, then the stream ends.
    let mut deleted = false;
    let changes = models.merge(samples).map_while(move |change| {
        if deleted {
            return None;
        }
        deleted = matches!(change, Ok(MissionEvent::Deleted { .. }));
        Some(sse(change))
    });
    let stream = tokio_stream::once(ready)
        .chain(changes)
        .map(Some)
        .merge(stop)
        .map_while(|item| item.map(Ok));
    Ok(Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}

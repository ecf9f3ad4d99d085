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
use tokio_stream::wrappers::WatchStream;
use tokio_stream::{Stream, StreamExt};

use super::blocking;
use super::error::ApiError;
use crate::service::Service;
use crate::service::events::{Lagged, MissionEvent};

/// Tells open event streams the service is stopping.
#[derive(Clone)]
pub struct Shutdown(pub watch::Receiver<bool>);

/// One SSE event: `samples`, `model`, `deleted` (the last), or `resync`
/// after falling behind (the client then refetches everything).
fn sse(event: Result<MissionEvent, Lagged>) -> Event {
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
        Err(Lagged) => Event::default().event("resync").data("{}"),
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
    let id = crate::api::parse::mission_id(&id)?;
    let watch = blocking(&s, move |s| s.watch_mission(&id)).await?;
    let ready = Event::default()
        .event("ready")
        .data(serde_json::json!({ "mission": watch.mission().id.as_str() }).to_string());
    // The stop signal is merged in as an item; the stream ends at it.
    let stop = WatchStream::new(shutdown)
        .filter(|stopping| *stopping)
        .map(|_| None);
    let stream = tokio_stream::once(ready)
        .chain(watch.map(sse))
        .map(Some)
        .merge(stop)
        .map_while(|item| item.map(Ok));
    Ok(Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}

//! `Missions.StreamTelemetry`: the protobuf side of the telemetry use case
//! ([`crate::service::telemetry`]); REST's `POST .../telemetry` is the other.

use std::sync::Arc;

use tonic::Status;

use super::ClientStream;

use super::convert::record_from;
use crate::api::auth::{Need, Principal};
use crate::api::grpc_proto::v1 as pb;
use crate::api::{blocking, parse};
use crate::service::{Service, ServiceError, TelemetryHeader};

/// Consumes the stream; replies with windows, samples stored and skips.
pub(super) async fn stream_telemetry(
    service: &Arc<Service>,
    mut stream: ClientStream<pb::TelemetryMessage>,
    principal: Principal,
) -> Result<pb::TelemetryReply, Status> {
    let first = stream.message().await?.ok_or_else(|| {
        Status::invalid_argument(
            "empty stream: the first message names the mission and carries the vehicle profile",
        )
    })?;
    principal
        .require(&Need::Ingest(first.mission_id.clone()))
        .map_err(|e| Status::from(ServiceError::from(e)))?;
    let id = parse::mission_id(&first.mission_id)?;
    let header = TelemetryHeader {
        vehicle_toml: first.vehicle_toml.clone(),
        domain: Some(first.domain.clone()).filter(|d| !d.is_empty()),
        window_s: first.window_s,
    };
    let mut session = blocking(service, move |s| s.open_telemetry(&id, header)).await?;
    let mut next = Some(first);
    loop {
        let message = match next.take() {
            Some(m) => m,
            None => match stream.message().await? {
                Some(m) => m,
                None => break,
            },
        };
        if !message.mission_id.is_empty() && message.mission_id != session.mission().as_str() {
            return Err(Status::invalid_argument(format!(
                "mission_id: a telemetry stream is for one mission: {} then {}",
                session.mission(),
                message.mission_id
            )));
        }
        let records = message
            .records
            .into_iter()
            .map(record_from)
            .collect::<Result<Vec<_>, _>>()?;
        session = blocking(service, move |s| {
            session.push(s, records)?;
            Ok(session)
        })
        .await?;
    }
    let report = blocking(service, move |s| session.finish(s)).await?;
    Ok(pb::TelemetryReply {
        windows: report.windows,
        samples: report.samples,
        total: report.total,
        skipped: report.skipped.into_iter().collect(),
    })
}

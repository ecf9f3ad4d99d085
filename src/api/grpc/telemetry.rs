//! `Missions.StreamTelemetry`: raw rover records windowed on the fly
//! (`crate::processing`), each batch of finished windows stored through the
//! same ingest path as `StreamSamples`.

use std::sync::Arc;

use tonic::{Status, Streaming};

use super::convert::record_from;
use crate::api::auth::{Need, Principal};
use crate::api::blocking;
use crate::api::grpc_proto::v1 as pb;
use crate::processing::{DEFAULT_WINDOW_S, Processor, VehicleProfile, WindowOutcome};
use crate::samples::Sample;
use crate::service::Service;

fn invalid(e: impl std::fmt::Display) -> Status {
    Status::invalid_argument(e.to_string())
}

fn samples_of(outcomes: Vec<WindowOutcome>) -> Vec<Sample> {
    outcomes.into_iter().filter_map(|o| o.result.ok()).collect()
}

/// Consumes the stream; replies with windows, samples stored and skips.
pub(super) async fn stream_telemetry(
    service: &Arc<Service>,
    mut stream: Streaming<pb::TelemetryMessage>,
    principal: Principal,
) -> Result<pb::TelemetryReply, Status> {
    let first = stream.message().await?.ok_or_else(|| {
        invalid("empty stream: the first message names the mission and carries the vehicle profile")
    })?;
    let mission = first.mission_id.clone();
    principal
        .require(&Need::Ingest(mission.clone()))
        .map_err(|e| Status::from(crate::service::ServiceError::from(e)))?;
    let id = mission.clone();
    blocking(service, move |s| s.mission(&id)).await?;
    let profile = VehicleProfile::from_toml(&first.vehicle_toml).map_err(invalid)?;
    let domain = if first.domain.is_empty() {
        mission.clone()
    } else {
        first.domain.clone()
    };
    let mut processor =
        Processor::new(profile, &domain, first.window_s.unwrap_or(DEFAULT_WINDOW_S))
            .map_err(invalid)?;
    let mut stored = 0u64;
    let store = |samples: Vec<Sample>, stored: u64| {
        let service = service.clone();
        let id = mission.clone();
        async move {
            let n = samples.len() as u64;
            let total = blocking(&service, move |s| s.ingest_mission_samples(&id, samples))
                .await
                .map_err(|e| {
                    let status = Status::from(e);
                    Status::new(
                        status.code(),
                        format!("{} ({stored} samples were stored before)", status.message()),
                    )
                })?;
            Ok::<_, Status>((n, total as u64))
        }
    };
    let mut total = None;
    let mut next = Some(first);
    loop {
        let message = match next.take() {
            Some(m) => m,
            None => match stream.message().await? {
                Some(m) => m,
                None => break,
            },
        };
        if !message.mission_id.is_empty() && message.mission_id != mission {
            return Err(invalid(format!(
                "a telemetry stream is for one mission: {} then {}",
                mission, message.mission_id
            )));
        }
        let mut samples = Vec::new();
        for record in message.records {
            let record = record_from(record)?;
            samples.extend(samples_of(processor.push(record).map_err(invalid)?));
        }
        if !samples.is_empty() {
            let (n, t) = store(samples, stored).await?;
            stored += n;
            total = Some(t);
        }
    }
    let last = samples_of(processor.finish());
    if !last.is_empty() {
        let (n, t) = store(last, stored).await?;
        stored += n;
        total = Some(t);
    }
    let total = match total {
        Some(t) => t,
        None => {
            let id = mission.clone();
            blocking(service, move |s| s.mission_sample_count(&id)).await? as u64
        }
    };
    let report = processor.report();
    tracing::info!(mission = %mission, windows = report.windows, samples = stored, skipped = ?report.skipped, "telemetry stream processed");
    Ok(pb::TelemetryReply {
        windows: report.windows as u64,
        samples: stored,
        total,
        skipped: report
            .skipped
            .iter()
            .map(|(k, v)| (k.clone(), *v as u64))
            .collect(),
    })
}

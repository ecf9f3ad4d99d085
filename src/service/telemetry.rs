//! Raw rover telemetry as a use case: records windowed on the fly
//! (`crate::processing`, method.md §1's samples), each group of finished
//! windows stored through the same ingest path as a sample batch. gRPC
//! `StreamTelemetry` and REST `POST /v1/missions/{id}/telemetry` both drive
//! a [`TelemetrySession`].

use std::collections::BTreeMap;

use crate::domain::{Batch, DomainName, FieldError, MissionId, Owner};
use crate::processing::{DEFAULT_WINDOW_S, Processor, Record, VehicleProfile, WindowOutcome};
use crate::samples::Sample;

use super::Service;
use super::error::ServiceError;

/// What a telemetry stream says before its records.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TelemetryHeader {
    /// The vehicle profile, as the TOML file `travd process --vehicle` reads.
    pub vehicle_toml: String,
    /// Surface label of the samples (default: the mission id).
    pub domain: Option<String>,
    /// Window length in seconds (default [`DEFAULT_WINDOW_S`]).
    pub window_s: Option<f64>,
}

/// What a finished telemetry stream did.
#[derive(Debug, Clone, PartialEq, serde::Serialize, utoipa::ToSchema)]
pub struct TelemetryReport {
    /// Windows closed.
    pub windows: u64,
    /// Samples stored from them.
    pub samples: u64,
    /// Samples the mission holds now.
    pub total: u64,
    /// Windows skipped, by reason.
    pub skipped: BTreeMap<String, u64>,
}

/// One mission's telemetry being windowed; what it has stored so far is
/// durable.
pub struct TelemetrySession {
    mission: MissionId,
    processor: Processor,
    stored: u64,
    total: Option<u64>,
}

impl Service {
    /// Starts windowing telemetry for mission `id`.
    pub fn open_telemetry(
        &self,
        id: &MissionId,
        header: TelemetryHeader,
    ) -> Result<TelemetrySession, ServiceError> {
        self.mission(id)?;
        let profile = VehicleProfile::from_toml(&header.vehicle_toml)
            .map_err(|e| FieldError::new("vehicle_toml", e.to_string()))?;
        let domain = match header.domain.as_deref() {
            None | Some("") => id.to_string(),
            Some(d) => DomainName::parse("domain", d)?.to_string(),
        };
        let processor = Processor::new(
            profile,
            &domain,
            header.window_s.unwrap_or(DEFAULT_WINDOW_S),
        )
        .map_err(|e| FieldError::new("window_s", e.to_string()))?;
        Ok(TelemetrySession {
            mission: id.clone(),
            processor,
            stored: 0,
            total: None,
        })
    }
}

impl TelemetrySession {
    /// The mission the stream is for.
    pub fn mission(&self) -> &MissionId {
        &self.mission
    }

    /// Windows `records` and stores the samples of the windows they close,
    /// durable before it returns. A refusal says how many samples earlier
    /// calls stored, so a client resends only from there.
    pub fn push(&mut self, service: &Service, records: Vec<Record>) -> Result<(), ServiceError> {
        let mut samples = Vec::new();
        for (i, record) in records.into_iter().enumerate() {
            let closed = self.processor.push(record).map_err(|e| {
                FieldError::new(
                    format!("records[{i}]"),
                    format!("{e} ({} samples were stored before)", self.stored),
                )
            })?;
            samples.extend(samples_of(closed));
        }
        self.store(service, samples)
    }

    /// Closes the last windows, stores them and reports.
    pub fn finish(mut self, service: &Service) -> Result<TelemetryReport, ServiceError> {
        let last = samples_of(self.processor.finish());
        self.store(service, last)?;
        let total = match self.total {
            Some(t) => t,
            None => service.mission_sample_count(&self.mission)? as u64,
        };
        let report = self.processor.report();
        tracing::info!(mission = %self.mission, windows = report.windows, samples = self.stored, skipped = ?report.skipped, "telemetry processed");
        Ok(TelemetryReport {
            windows: report.windows as u64,
            samples: self.stored,
            total,
            skipped: report
                .skipped
                .iter()
                .map(|(k, v)| (k.clone(), *v as u64))
                .collect(),
        })
    }

    fn store(&mut self, service: &Service, samples: Vec<Sample>) -> Result<(), ServiceError> {
        if samples.is_empty() {
            return Ok(());
        }
        let stored = self.stored;
        let with_context = |e: ServiceError| match e {
            ServiceError::Field(f) => ServiceError::Field(FieldError::new(
                f.field,
                format!("{} ({stored} samples were stored before)", f.reason),
            )),
            other => other,
        };
        let batch = Batch::parse(Owner::Mission(self.mission.as_str()), samples)
            .map_err(|e| with_context(e.into()))?;
        let n = batch.len() as u64;
        let total = service
            .ingest_mission_samples(&self.mission, batch)
            .map_err(with_context)?;
        self.stored += n;
        self.total = Some(total.total as u64);
        Ok(())
    }
}

fn samples_of(outcomes: Vec<WindowOutcome>) -> Vec<Sample> {
    outcomes.into_iter().filter_map(|o| o.result.ok()).collect()
}

//! Between protobuf messages and the service's types.

use crate::api::grpc_proto::v1 as pb;
use crate::domain::{
    FieldError, IndexDraft, Mission, MissionDraft, MissionPatchDraft, SourceDomain,
};
use crate::processing::Record;
use crate::samples::Sample;
use crate::service::model_views::ModelDetail;
use crate::service::prediction_views::{
    Kernel, PointSummary, PointSupport, RiskLabel, SourceSummary,
};
use crate::service::{ModelView, PointRisk, ReferenceView, ServiceError};

fn non_empty(s: String) -> Option<String> {
    (!s.is_empty()).then_some(s)
}

/// A protobuf sample as a measured sample (validated later by the service).
pub fn sample_from(p: pb::Sample) -> Sample {
    Sample {
        domain: p.domain,
        pitch_deg: p.pitch_deg,
        roll_deg: p.roll_deg,
        roughness_m: p.roughness_m,
        slip: p.slip,
        power_w: p.power_w,
        anchor: false,
        rover: non_empty(p.rover),
        time: non_empty(p.time),
    }
}

/// A sample as protobuf (public for gRPC clients written in Rust).
pub fn sample_to(s: &Sample) -> pb::Sample {
    pb::Sample {
        domain: s.domain.clone(),
        pitch_deg: s.pitch_deg,
        roll_deg: s.roll_deg,
        roughness_m: s.roughness_m,
        slip: s.slip,
        power_w: s.power_w,
        rover: s.rover.clone().unwrap_or_default(),
        time: s.time.clone().unwrap_or_default(),
    }
}

/// A source domain as protobuf.
pub fn domain_to(d: &SourceDomain) -> pb::Domain {
    pb::Domain {
        name: d.name.to_string(),
        description: d.description.clone(),
        anchors: d.anchors.iter().map(sample_to).collect(),
        provenance: d.provenance.clone().unwrap_or_default(),
        data_version: d.data_version,
    }
}

/// A mission as protobuf.
pub fn mission_to(m: &Mission) -> pb::Mission {
    pb::Mission {
        id: m.id.to_string(),
        name: m.name.to_string(),
        sources: m.sources.iter().map(ToString::to_string).collect(),
        default_sources: m.default_sources,
        indices: m
            .indices
            .iter()
            .map(|(i, s)| pb::IndexSettings {
                index: i.name().into(),
                lambda_threshold: Some(s.lambda_threshold.get()),
                learning: Some(s.learning.name().into()),
            })
            .collect(),
        seed: m.seed,
        features: m.features.iter().map(|f| f.name().into()).collect(),
    }
}

/// A protobuf mission request as the draft both transports build: an
/// unset `sources` is every domain, no indices the defaults.
pub fn mission_draft(r: pb::CreateMissionRequest) -> MissionDraft {
    MissionDraft {
        name: r.name,
        sources: r.sources.map(|s| s.names),
        indices: (!r.indices.is_empty()).then(|| index_drafts(r.indices)),
        features: (!r.features.is_empty()).then_some(r.features),
        seed: Some(r.seed),
    }
}

/// Each index's settings as the draft both transports build.
fn index_drafts(list: Vec<pb::IndexSettings>) -> Vec<IndexDraft> {
    list.into_iter()
        .map(|s| IndexDraft {
            index: s.index,
            lambda_threshold: s.lambda_threshold,
            learning: s.learning.filter(|l| !l.is_empty()),
        })
        .collect()
}

/// A protobuf mission change as the draft both transports build.
pub fn mission_patch_draft(r: pb::UpdateMissionRequest) -> Result<MissionPatchDraft, FieldError> {
    use pb::update_mission_request::SourcesChange;
    let sources = match r.sources_change {
        None => None,
        Some(SourcesChange::Sources(list)) => Some(Some(list.names)),
        Some(SourcesChange::LibrarySources(true)) => Some(None),
        Some(SourcesChange::LibrarySources(false)) => {
            return Err(FieldError::new(
                "library_sources",
                "is false: set it true for every domain of the library, or leave it unset",
            ));
        }
    };
    Ok(MissionPatchDraft {
        name: r.name,
        sources,
        indices: (!r.indices.is_empty()).then(|| index_drafts(r.indices)),
    })
}

/// A model view as protobuf: typed, and with the JSON export too when the
/// view carries training data (the caller asked `with_data`).
pub fn model_to(v: &ModelView) -> Result<pb::Model, ServiceError> {
    let export_json = match &v.model {
        Some(m) if m.training_data.is_some() => {
            serde_json::to_vec(m).map_err(|e| ServiceError::Internal(e.to_string()))?
        }
        _ => Vec::new(),
    };
    Ok(pb::Model {
        version: v.version,
        status: v.status.name().into(),
        trained_on: v.trained_on as u64,
        error: v.error.clone().unwrap_or_default(),
        trained_at_unix_s: v.trained_at.unwrap_or_default(),
        history: v
            .history
            .iter()
            .map(|h| pb::VersionInfo {
                version: h.version,
                trained_at_unix_s: h.trained_at,
                trained_on: h.trained_on as u64,
                objective: h.objective,
            })
            .collect(),
        detail: v.model.as_ref().map(detail_to),
        export_json,
        left_out: v.left_out.clone(),
    })
}

/// A model export's fields as protobuf.
fn detail_to(m: &ModelDetail) -> pb::ModelDetail {
    pb::ModelDetail {
        index: m.index.clone(),
        kernel: m.kernel.name().into(),
        features: m.features.clone(),
        method: m.method.clone(),
        sigma_t: m.sigma_t,
        lambda_threshold: m.lambda_threshold,
        dissimilar_weight: m.dissimilar_weight,
        grown_noise_weight: m.grown_noise_weight,
        objective: m.objective,
        seed: m.seed,
        lambda_candidates: m.search.lambda_candidates as u64,
        sigma_grid: m.search.sigma_grid.clone(),
        folds: m.search.folds as u64,
        full_search_samples: m.search.full_search_samples as u64,
        components: m
            .components
            .iter()
            .map(|c| pb::ModelComponent {
                source: c.source.clone(),
                lambda: c.lambda,
                weight: c.weight,
                normalization_mean: c.normalization.mean,
                normalization_std: c.normalization.std,
                hyperparameters: Some(hyperparameters_to(&c.hyperparameters)),
                noise_variance: c.noise_variance,
                noise_growth: c.noise_growth.clone(),
            })
            .collect(),
        n_target: m.n_target as u64,
    }
}

fn hyperparameters_to(k: &Kernel) -> pb::Hyperparameters {
    use pb::hyperparameters::Kernel as Pb;
    pb::Hyperparameters {
        kernel: Some(match k {
            Kernel::SquaredExponential(k) => Pb::SquaredExponential(pb::SquaredExponential {
                a1: k.a1,
                a2: k.a2.clone(),
            }),
            Kernel::Linear(k) => Pb::Linear(pb::Linear { a3: k.a3, a4: k.a4 }),
            Kernel::LinearSe(k) => Pb::LinearSe(pb::LinearSe {
                a3: k.a3,
                a4: k.a4,
                a1: k.a1,
                a2: k.a2.clone(),
            }),
        }),
    }
}

/// A reference GPR view as protobuf.
pub fn reference_to(v: &ReferenceView) -> pb::ReferenceModel {
    let m = v.model.as_ref();
    pb::ReferenceModel {
        domain: v.domain.to_string(),
        index: v.index.name().into(),
        hyperparameters: m.map(|m| hyperparameters_to(&m.hyperparameters)),
        normalization_mean: m.map_or(0.0, |m| m.normalization.mean),
        normalization_std: m.map_or(0.0, |m| m.normalization.std),
        noise_variance: m.map_or(0.0, |m| m.noise_variance),
        log_marginal_likelihood: m.map_or(0.0, |m| m.log_marginal_likelihood),
        n_training: m.map_or(0, |m| m.n_training as u64),
        status: v.status.name().into(),
        data_version: v.data_version,
        version: v.version.unwrap_or_default(),
        error: v.error.clone().unwrap_or_default(),
        fitted_at_unix_s: m.map_or(0.0, |m| m.fitted_at),
    }
}

/// A point summary as protobuf.
pub fn point_to(p: &PointSummary) -> pb::PointPrediction {
    pb::PointPrediction {
        x: p.x.clone(),
        mean: p.mean,
        variance: p.variance,
        latent_variance: p.latent_variance,
        interval95_lower: p.interval95[0],
        interval95_upper: p.interval95[1],
        p_risk: p.p_risk,
        components: p
            .components
            .iter()
            .flatten()
            .map(|c| pb::Component {
                source: c.source.to_string(),
                lambda: c.lambda,
                weight: c.weight,
                mean: c.mean,
                variance: c.variance,
                grown_noise: c.grown_noise,
            })
            .collect(),
        support: Some(support_to(&p.support)),
    }
}

/// Where a point stands on the model's data, as protobuf.
pub fn support_to(s: &PointSupport) -> pb::Support {
    pb::Support {
        in_target_box: s.in_target_box,
        supported_weight: s.supported_weight,
        extrapolated: s.extrapolated,
    }
}

/// Positions of extrapolated points as protobuf (a query holds at most
/// 10,000 points, well inside u32).
pub fn positions_to(positions: &[usize]) -> Vec<u32> {
    positions
        .iter()
        .map(|&i| u32::try_from(i).unwrap_or(u32::MAX))
        .collect()
}

/// A source's part in a mixture as protobuf.
pub fn source_to(s: &SourceSummary) -> pb::SourceSummary {
    pb::SourceSummary {
        source: s.source.clone(),
        weight: s.weight,
        lambda: s.lambda,
        components: s.components as u64,
    }
}

/// A point risk as protobuf.
pub fn risk_to(p: &PointRisk) -> pb::PointRisk {
    pb::PointRisk {
        x: p.x.clone(),
        p_risk: p.p_risk,
        label: match p.label {
            RiskLabel::High => "high".into(),
            RiskLabel::Low => "low".into(),
        },
        cvar: p.cvar,
        support: Some(support_to(&p.support)),
    }
}

/// A protobuf telemetry record as a processing record.
pub fn record_from(r: pb::TelemetryRecord) -> Result<Record, ServiceError> {
    use pb::telemetry_record::Kind;
    let t = r.t;
    let fixed = |what: &str, v: &[f64], n: usize| -> Result<(), ServiceError> {
        if v.len() == n {
            Ok(())
        } else {
            Err(ServiceError::Invalid(format!(
                "a {what} has {} values, not {n}",
                v.len()
            )))
        }
    };
    Ok(match r.kind {
        Some(Kind::Encoder(e)) => Record::Encoder {
            t,
            wheel: e.wheel,
            counts: e.counts,
        },
        Some(Kind::Motor(m)) => Record::Motor {
            t,
            motor: m.motor,
            voltage: m.voltage,
            current: m.current,
        },
        Some(Kind::Pose(p)) => {
            fixed("pose position", &p.position, 3)?;
            fixed("pose orientation", &p.orientation, 4)?;
            Record::Pose {
                t,
                position: [p.position[0], p.position[1], p.position[2]],
                orientation: [
                    p.orientation[0],
                    p.orientation[1],
                    p.orientation[2],
                    p.orientation[3],
                ],
            }
        }
        Some(Kind::Cloud(c)) => {
            if c.xyz.len() % 3 != 0 {
                return Err(ServiceError::Invalid(format!(
                    "a cloud has {} coordinates, not a multiple of 3",
                    c.xyz.len()
                )));
            }
            Record::Cloud {
                t,
                points: c.xyz.chunks(3).map(|p| [p[0], p[1], p[2]]).collect(),
            }
        }
        None => {
            return Err(ServiceError::Invalid(
                "a telemetry record has no kind".into(),
            ));
        }
    })
}

/// A processing record as protobuf (for Rust clients and tests).
pub fn record_to(r: &Record) -> pb::TelemetryRecord {
    use pb::telemetry_record::Kind;
    let (t, kind) = match r {
        Record::Encoder { t, wheel, counts } => (
            *t,
            Kind::Encoder(pb::EncoderReading {
                wheel: wheel.clone(),
                counts: *counts,
            }),
        ),
        Record::Motor {
            t,
            motor,
            voltage,
            current,
        } => (
            *t,
            Kind::Motor(pb::MotorReading {
                motor: motor.clone(),
                voltage: *voltage,
                current: *current,
            }),
        ),
        Record::Pose {
            t,
            position,
            orientation,
        } => (
            *t,
            Kind::Pose(pb::PoseReading {
                position: position.to_vec(),
                orientation: orientation.to_vec(),
            }),
        ),
        Record::Cloud { t, points } => (
            *t,
            Kind::Cloud(pb::CloudReading {
                xyz: points.iter().flatten().copied().collect(),
            }),
        ),
    };
    pb::TelemetryRecord {
        t,
        kind: Some(kind),
    }
}

/// An ingest's acknowledgement.
pub(super) fn ingest_to(ingested: crate::service::Ingested) -> pb::IngestReply {
    pb::IngestReply {
        accepted: ingested.accepted as u64,
        total: ingested.total as u64,
        replayed: ingested.replayed,
    }
}

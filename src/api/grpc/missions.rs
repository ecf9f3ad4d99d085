//! `travd.v1.Missions`.

use std::sync::Arc;

use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};

use super::convert::{
    domain_to, mission_draft, mission_patch_draft, mission_to, model_to, point_to, positions_to,
    risk_to, source_to,
};
use crate::api::auth::Need;
use crate::api::blocking;
use crate::api::grpc_proto::v1 as pb;
use crate::api::guard::{principal_of, require_ingest};
use crate::api::parse;
use crate::domain::query::{
    DEFAULT_CURVE_FROM, DEFAULT_CURVE_INDEX, DEFAULT_CURVE_STEP, DEFAULT_CURVE_TO, OnExtrapolation,
    PointDetail,
};
use crate::domain::{Batch, BatchKey, MissionPatch, MissionSpec, Owner};
use crate::service::events::MissionEvent;
use crate::service::{CurveInputs, PredictQuery, Promotion, Service, ServiceError};

/// Whether a WatchModel of `index` reads the model again after `change`:
/// a new model of that index, or the mission's deletion (whose error
/// ends the stream).
fn watched(change: &MissionEvent, index: crate::samples::Index) -> bool {
    match change {
        MissionEvent::Model { index: i, .. } => *i == index,
        MissionEvent::Deleted { .. } => true,
        MissionEvent::Samples { .. } => false,
    }
}

/// The Missions service.
pub struct MissionsApi {
    pub(super) service: Arc<Service>,
    pub(super) shutdown: tokio::sync::watch::Receiver<bool>,
    pub(super) limits: crate::api::limits::Limits,
}

impl MissionsApi {
    fn client_stream<T>(&self, inner: Streaming<T>) -> super::ClientStream<T> {
        super::ClientStream::new(inner, self.limits, self.shutdown.clone())
    }
}

pub(super) fn points(x: Vec<pb::Point>) -> Vec<Vec<f64>> {
    x.into_iter().map(|p| p.x).collect()
}

/// A protobuf batch for mission `id`, parsed as REST parses its body.
fn batch(
    id: &crate::domain::MissionId,
    samples: Vec<pb::Sample>,
    batch_id: &str,
) -> Result<Batch, Status> {
    let key = BatchKey::parse("batch_id", batch_id).map_err(ServiceError::from)?;
    let samples = samples.into_iter().map(super::sample_from).collect();
    Ok(Batch::parse(Owner::Mission(id.as_str()), samples)
        .map_err(ServiceError::from)?
        .with_key(key))
}

/// Adds how many samples earlier messages stored to a refusal, so the
/// rover resends only from the refused one.
fn after_stored(status: Status, accepted: u64) -> Status {
    Status::new(
        status.code(),
        format!(
            "{} ({accepted} samples of earlier messages were stored)",
            status.message()
        ),
    )
}

#[tonic::async_trait]
impl pb::missions_server::Missions for MissionsApi {
    async fn create_mission(
        &self,
        r: Request<pb::CreateMissionRequest>,
    ) -> Result<Response<pb::Mission>, Status> {
        let spec = MissionSpec::parse(mission_draft(r.into_inner())).map_err(ServiceError::from)?;
        let mission = blocking(&self.service, move |s| s.create_mission(spec)).await?;
        Ok(Response::new(mission_to(&mission)))
    }

    async fn list_missions(
        &self,
        _: Request<pb::ListMissionsRequest>,
    ) -> Result<Response<pb::ListMissionsReply>, Status> {
        let missions = blocking(&self.service, |s| s.missions()).await?;
        Ok(Response::new(pb::ListMissionsReply {
            missions: missions.iter().map(mission_to).collect(),
        }))
    }

    async fn get_mission(
        &self,
        r: Request<pb::MissionRef>,
    ) -> Result<Response<pb::Mission>, Status> {
        let id = parse::mission_id(&r.into_inner().id)?;
        let mission = blocking(&self.service, move |s| s.mission(&id)).await?;
        Ok(Response::new(mission_to(&mission)))
    }

    async fn update_mission(
        &self,
        r: Request<pb::UpdateMissionRequest>,
    ) -> Result<Response<pb::Mission>, Status> {
        let r = r.into_inner();
        let id = parse::mission_id(&r.id)?;
        let draft = mission_patch_draft(r).map_err(ServiceError::from)?;
        let patch = MissionPatch::parse(draft).map_err(ServiceError::from)?;
        let mission = blocking(&self.service, move |s| s.update_mission(&id, patch)).await?;
        Ok(Response::new(mission_to(&mission)))
    }

    async fn delete_mission(
        &self,
        r: Request<pb::MissionRef>,
    ) -> Result<Response<pb::DeleteMissionReply>, Status> {
        let id = parse::mission_id(&r.into_inner().id)?;
        blocking(&self.service, move |s| s.delete_mission(&id)).await?;
        Ok(Response::new(pb::DeleteMissionReply {}))
    }

    async fn append_samples(
        &self,
        r: Request<pb::AppendSamplesRequest>,
    ) -> Result<Response<pb::IngestReply>, Status> {
        require_ingest(&r, &r.get_ref().mission_id)?;
        let r = r.into_inner();
        let id = parse::mission_id(&r.mission_id)?;
        let batch = batch(&id, r.samples, &r.batch_id)?;
        let ingested =
            blocking(&self.service, move |s| s.ingest_mission_samples(&id, batch)).await?;
        Ok(Response::new(super::convert::ingest_to(ingested)))
    }

    async fn stream_samples(
        &self,
        r: Request<Streaming<pb::AppendSamplesRequest>>,
    ) -> Result<Response<pb::IngestReply>, Status> {
        let principal = principal_of(&r);
        let mut stream = self.client_stream(r.into_inner());
        let mut accepted = 0u64;
        let mut total = 0u64;
        // Each message is stored (durably) before the next is read, so what
        // the reply counts is exactly what survives a crash after it.
        while let Some(message) = stream
            .message()
            .await
            .map_err(|e| after_stored(e, accepted))?
        {
            principal
                .require(&Need::Ingest(message.mission_id.clone()))
                .map_err(|e| Status::from(ServiceError::from(e)))?;
            let id = parse::mission_id(&message.mission_id)
                .map_err(|e| after_stored(e.into(), accepted))?;
            let batch = batch(&id, message.samples, &message.batch_id)
                .map_err(|e| after_stored(e, accepted))?;
            let n = batch.len() as u64;
            if accepted + n > super::MAX_STREAM_SAMPLES {
                return Err(Status::resource_exhausted(format!(
                    "a stream carries at most {} samples ({accepted} were stored): open a new stream",
                    super::MAX_STREAM_SAMPLES
                )));
            }
            total = blocking(&self.service, move |s| s.ingest_mission_samples(&id, batch))
                .await
                .map_err(|e| after_stored(e.into(), accepted))?
                .total as u64;
            accepted += n;
        }
        Ok(Response::new(pb::IngestReply {
            accepted,
            total,
            replayed: false,
        }))
    }

    async fn list_samples(
        &self,
        r: Request<pb::ListSamplesRequest>,
    ) -> Result<Response<pb::SamplePage>, Status> {
        let r = r.into_inner();
        let id = parse::mission_id(&r.mission_id)?;
        let limit = r.limit.map(|l| usize::try_from(l).unwrap_or(usize::MAX));
        let page = blocking(&self.service, move |s| {
            s.mission_samples_page(&id, r.after, limit)
        })
        .await?;
        Ok(Response::new(pb::SamplePage {
            samples: page.samples.iter().map(super::sample_to).collect(),
            next: page.next,
            total: page.total as u64,
        }))
    }

    async fn get_model(&self, r: Request<pb::ModelRequest>) -> Result<Response<pb::Model>, Status> {
        let r = r.into_inner();
        let (id, index) = (parse::mission_id(&r.mission_id)?, parse::index(&r.index)?);
        let view = blocking(&self.service, move |s| {
            s.mission_model(&id, index, r.with_data)
        })
        .await?;
        Ok(Response::new(model_to(&view)?))
    }

    type WatchModelStream = ReceiverStream<Result<pb::Model, Status>>;

    async fn watch_model(
        &self,
        r: Request<pb::ModelRequest>,
    ) -> Result<Response<Self::WatchModelStream>, Status> {
        let r = r.into_inner();
        let (id, index) = (parse::mission_id(&r.mission_id)?, parse::index(&r.index)?);
        let with_data = r.with_data;
        let (mut watch, current) = {
            let id = id.clone();
            blocking(&self.service, move |s| {
                let watch = s.watch_mission(&id)?;
                Ok((watch, s.mission_model(&id, index, with_data)?))
            })
            .await?
        };
        let (tx, rx) = tokio::sync::mpsc::channel(8);
        let service = self.service.clone();
        let mut shutdown = self.shutdown.clone();
        tokio::spawn(async move {
            if tx
                .send(model_to(&current).map_err(Status::from))
                .await
                .is_err()
            {
                return;
            }
            loop {
                // A watcher that left ends its task now, not at the next
                // model change (which may never come).
                let change = tokio::select! {
                    c = watch.next() => c,
                    _ = shutdown.wait_for(|s| *s) => return,
                    _ = tx.closed() => return,
                };
                // Changes may have been missed (`Lagged`): the current
                // model again is this stream's way to read it again.
                let resend = match &change {
                    Some(Ok(change)) => watched(change, index),
                    Some(Err(_)) => true,
                    None => false,
                };
                match change {
                    Some(_) if resend => {
                        let id = id.clone();
                        let view =
                            blocking(&service, move |s| s.mission_model(&id, index, with_data))
                                .await
                                .and_then(|v| model_to(&v))
                                .map_err(Status::from);
                        // An error (the mission was deleted) ends the stream.
                        let last = view.is_err();
                        if tx.send(view).await.is_err() || last {
                            return;
                        }
                    }
                    Some(_) => {}
                    None => return,
                }
            }
        });
        Ok(Response::new(ReceiverStream::new(rx)))
    }

    async fn predict(
        &self,
        r: Request<pb::PredictRequest>,
    ) -> Result<Response<pb::PredictReply>, Status> {
        let r = r.into_inner();
        let (id, index) = (parse::mission_id(&r.mission_id)?, parse::index(&r.index)?);
        let x = points(r.x);
        let on_extrapolation = OnExtrapolation::parse("on_extrapolation", &r.on_extrapolation)
            .map_err(ServiceError::from)?;
        let query = PredictQuery {
            index,
            y_threshold: r.y_threshold,
            on_extrapolation,
            detail: PointDetail::with_components(r.components),
        };
        let p = crate::api::predict(&self.service, id, x, query).await?;
        Ok(with_extrapolation_metadata(
            &p.extrapolated,
            pb::PredictReply {
                model_version: p.model_version,
                points: p.points.iter().map(point_to).collect(),
                sources: p.sources.iter().map(source_to).collect(),
                extrapolated: positions_to(&p.extrapolated),
            },
        ))
    }

    async fn risk(&self, r: Request<pb::RiskRequest>) -> Result<Response<pb::RiskReply>, Status> {
        let r = r.into_inner();
        let (id, index) = (parse::mission_id(&r.mission_id)?, parse::index(&r.index)?);
        let x = points(r.x);
        let on_extrapolation = OnExtrapolation::parse("on_extrapolation", &r.on_extrapolation)
            .map_err(ServiceError::from)?;
        let answer = blocking(&self.service, move |s| {
            s.risk(
                &id,
                index,
                &x,
                r.y_threshold,
                r.p_threshold,
                r.cvar_alpha,
                on_extrapolation,
            )
        })
        .await?;
        Ok(with_extrapolation_metadata(
            &answer.extrapolated,
            pb::RiskReply {
                model_version: answer.model_version,
                points: answer.points.iter().map(risk_to).collect(),
                extrapolated: positions_to(&answer.extrapolated),
            },
        ))
    }

    async fn evaluate_route(
        &self,
        r: Request<pb::RouteRequest>,
    ) -> Result<Response<pb::RouteReply>, Status> {
        super::routes::evaluate(&self.service, r.into_inner()).await
    }

    async fn compare_routes(
        &self,
        r: Request<pb::CompareRoutesRequest>,
    ) -> Result<Response<pb::CompareRoutesReply>, Status> {
        super::routes::compare(&self.service, r.into_inner()).await
    }

    async fn plan(&self, r: Request<pb::PlanRequest>) -> Result<Response<pb::PlanReply>, Status> {
        super::maps::plan(&self.service, r.into_inner()).await
    }

    async fn get_map_layer(
        &self,
        r: Request<pb::MapLayerRequest>,
    ) -> Result<Response<pb::MapLayerReply>, Status> {
        super::map_layers::map_layer(&self.service, r.into_inner()).await
    }

    async fn suggest_samples(
        &self,
        r: Request<pb::SuggestSamplesRequest>,
    ) -> Result<Response<pb::SuggestSamplesReply>, Status> {
        super::sampling::suggest_samples(&self.service, r.into_inner()).await
    }

    async fn curve(
        &self,
        r: Request<pb::CurveRequest>,
    ) -> Result<Response<pb::CurveReply>, Status> {
        let r = r.into_inner();
        let id = parse::mission_id(&r.mission_id)?;
        let index = if r.index.is_empty() {
            DEFAULT_CURVE_INDEX
        } else {
            parse::index(&r.index)?
        };
        let curve = blocking(&self.service, move |s| {
            s.curve(
                &id,
                index,
                r.from.unwrap_or(DEFAULT_CURVE_FROM),
                r.to.unwrap_or(DEFAULT_CURVE_TO),
                r.step.unwrap_or(DEFAULT_CURVE_STEP),
                r.y_threshold,
                &CurveInputs {
                    roll_deg: r.roll_deg,
                    roughness_m: r.roughness_m,
                    detail: PointDetail::with_components(r.components),
                },
            )
        })
        .await?;
        Ok(Response::new(pb::CurveReply {
            model_version: curve.model_version,
            index: curve.index.name().into(),
            y_threshold: curve.y_threshold,
            points: curve.points.iter().map(point_to).collect(),
            extrapolated: positions_to(&curve.extrapolated),
        }))
    }

    async fn promote(
        &self,
        r: Request<pb::PromoteRequest>,
    ) -> Result<Response<pb::Domain>, Status> {
        let r = r.into_inner();
        let id = parse::mission_id(&r.mission_id)?;
        let request = Promotion {
            domain: r.domain,
            description: (!r.description.is_empty()).then_some(r.description),
        };
        let domain = blocking(&self.service, move |s| s.promote(&id, request)).await?;
        Ok(Response::new(domain_to(&domain)))
    }

    async fn stream_telemetry(
        &self,
        r: Request<Streaming<pb::TelemetryMessage>>,
    ) -> Result<Response<pb::TelemetryReply>, Status> {
        let principal = principal_of(&r);
        let reply = super::telemetry::stream_telemetry(
            &self.service,
            self.client_stream(r.into_inner()),
            principal,
        )
        .await?;
        Ok(Response::new(reply))
    }
}

/// `reply` with `travd-extrapolated` metadata listing the points no data
/// surrounds (the REST answer's `Warning` header); none when there are none.
fn with_extrapolation_metadata<T>(extrapolated: &[usize], reply: T) -> Response<T> {
    let mut response = Response::new(reply);
    if !extrapolated.is_empty() {
        let list: Vec<String> = extrapolated.iter().map(usize::to_string).collect();
        if let Ok(value) = list.join(",").parse() {
            response.metadata_mut().insert("travd-extrapolated", value);
        }
    }
    response
}

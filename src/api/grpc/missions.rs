//! `travd.v1.Missions`.

use std::sync::Arc;

use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};

use super::convert::{
    domain_to, indices_from, mission_to, model_to, point_to, risk_to, sample_from,
};
use crate::api::auth::Need;
use crate::api::blocking;
use crate::api::grpc_proto::v1 as pb;
use crate::api::guard::{principal_of, require_ingest};
use crate::samples::Index;
use crate::service::{NewMission, Promotion, Service};

/// The Missions service.
pub struct MissionsApi {
    pub(super) service: Arc<Service>,
    pub(super) shutdown: tokio::sync::watch::Receiver<bool>,
}

fn points(x: Vec<pb::Point>) -> Vec<Vec<f64>> {
    x.into_iter().map(|p| p.x).collect()
}

#[tonic::async_trait]
impl pb::missions_server::Missions for MissionsApi {
    async fn create_mission(
        &self,
        r: Request<pb::CreateMissionRequest>,
    ) -> Result<Response<pb::Mission>, Status> {
        let r = r.into_inner();
        let indices = if r.indices.is_empty() {
            None
        } else {
            Some(indices_from(r.indices)?)
        };
        let request = NewMission {
            name: r.name,
            sources: (!r.sources.is_empty()).then_some(r.sources),
            indices,
            features: None,
            seed: r.seed,
        };
        let mission = blocking(&self.service, move |s| s.create_mission(request)).await?;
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
        let id = r.into_inner().id;
        let mission = blocking(&self.service, move |s| s.mission(&id)).await?;
        Ok(Response::new(mission_to(&mission)))
    }

    async fn append_samples(
        &self,
        r: Request<pb::AppendSamplesRequest>,
    ) -> Result<Response<pb::IngestReply>, Status> {
        require_ingest(&r, &r.get_ref().mission_id)?;
        let r = r.into_inner();
        let samples: Vec<_> = r.samples.into_iter().map(sample_from).collect();
        let accepted = samples.len() as u64;
        let total = blocking(&self.service, move |s| {
            s.ingest_mission_samples(&r.mission_id, samples)
        })
        .await?;
        Ok(Response::new(pb::IngestReply {
            accepted,
            total: total as u64,
        }))
    }

    async fn stream_samples(
        &self,
        r: Request<Streaming<pb::AppendSamplesRequest>>,
    ) -> Result<Response<pb::IngestReply>, Status> {
        let principal = principal_of(&r);
        let mut stream = r.into_inner();
        let mut accepted = 0u64;
        let mut total = 0u64;
        // Each message is stored (durably) before the next is read, so what
        // the reply counts is exactly what survives a crash after it.
        while let Some(batch) = stream.message().await? {
            principal
                .require(&Need::Ingest(batch.mission_id.clone()))
                .map_err(|e| Status::from(crate::service::ServiceError::from(e)))?;
            let samples: Vec<_> = batch.samples.into_iter().map(sample_from).collect();
            let n = samples.len() as u64;
            if accepted + n > super::MAX_STREAM_SAMPLES {
                return Err(Status::resource_exhausted(format!(
                    "a stream carries at most {} samples ({accepted} were stored): open a new stream",
                    super::MAX_STREAM_SAMPLES
                )));
            }
            let id = batch.mission_id;
            total = blocking(&self.service, move |s| {
                s.ingest_mission_samples(&id, samples)
            })
            .await
            .map_err(|e| {
                // Earlier messages are stored: say how many, so the rover
                // resends only from the refused one.
                let status = Status::from(e);
                Status::new(
                    status.code(),
                    format!(
                        "{} ({accepted} samples of earlier messages were stored)",
                        status.message()
                    ),
                )
            })? as u64;
            accepted += n;
        }
        Ok(Response::new(pb::IngestReply { accepted, total }))
    }

    async fn get_model(&self, r: Request<pb::ModelRequest>) -> Result<Response<pb::Model>, Status> {
        let r = r.into_inner();
        let view = blocking(&self.service, move |s| {
            s.mission_model(&r.mission_id, &r.index, r.with_data)
        })
        .await?;
        Ok(Response::new(model_to(&view)))
    }

    type WatchModelStream = ReceiverStream<Result<pb::Model, Status>>;

    async fn watch_model(
        &self,
        r: Request<pb::ModelRequest>,
    ) -> Result<Response<Self::WatchModelStream>, Status> {
        let r = r.into_inner();
        let index = Index::parse(&r.index).map_err(|e| Status::invalid_argument(e.to_string()))?;
        let mut changes = self.service.subscribe_models();
        let (mission, with_data) = (r.mission_id.clone(), r.with_data);
        let current = blocking(&self.service, move |s| {
            s.mission_model(&r.mission_id, &r.index, r.with_data)
        })
        .await?;
        let (tx, rx) = tokio::sync::mpsc::channel(8);
        let service = self.service.clone();
        let mut shutdown = self.shutdown.clone();
        tokio::spawn(async move {
            if tx.send(Ok(model_to(&current))).await.is_err() {
                return;
            }
            loop {
                let change = tokio::select! {
                    c = changes.recv() => c,
                    _ = shutdown.wait_for(|s| *s) => return,
                };
                match change {
                    Ok((m, i)) if m == mission && i == index => {
                        let (m, name) = (mission.clone(), index.name());
                        let view =
                            match blocking(&service, move |s| s.mission_model(&m, name, with_data))
                                .await
                            {
                                Ok(v) => Ok(model_to(&v)),
                                Err(e) => Err(Status::from(e)),
                            };
                        if tx.send(view).await.is_err() {
                            return;
                        }
                    }
                    Ok(_) | Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => return,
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
        let x = points(r.x);
        let y_threshold = r.y_threshold.unwrap_or(0.6);
        let p = blocking(&self.service, move |s| {
            s.predict(&r.mission_id, &r.index, &x, y_threshold)
        })
        .await?;
        Ok(Response::new(pb::PredictReply {
            model_version: p.model_version,
            points: p.points.iter().map(point_to).collect(),
        }))
    }

    async fn risk(&self, r: Request<pb::RiskRequest>) -> Result<Response<pb::RiskReply>, Status> {
        let r = r.into_inner();
        let x = points(r.x);
        let answer = blocking(&self.service, move |s| {
            s.risk(
                &r.mission_id,
                &r.index,
                &x,
                r.y_threshold,
                r.p_threshold,
                r.cvar_alpha,
            )
        })
        .await?;
        Ok(Response::new(pb::RiskReply {
            model_version: answer.model_version,
            points: answer.points.iter().map(risk_to).collect(),
        }))
    }

    async fn curve(
        &self,
        r: Request<pb::CurveRequest>,
    ) -> Result<Response<pb::CurveReply>, Status> {
        let r = r.into_inner();
        let index = if r.index.is_empty() {
            "slip".to_string()
        } else {
            r.index
        };
        let curve = blocking(&self.service, move |s| {
            s.curve(
                &r.mission_id,
                &index,
                r.from.unwrap_or(0.0),
                r.to.unwrap_or(30.0),
                r.step.unwrap_or(0.5),
                r.y_threshold.unwrap_or(0.6),
            )
        })
        .await?;
        Ok(Response::new(pb::CurveReply {
            model_version: curve.model_version,
            index: curve.index.name().into(),
            y_threshold: curve.y_threshold,
            points: curve.points.iter().map(point_to).collect(),
        }))
    }

    async fn promote(
        &self,
        r: Request<pb::PromoteRequest>,
    ) -> Result<Response<pb::Domain>, Status> {
        let r = r.into_inner();
        let request = Promotion {
            domain: r.domain,
            description: (!r.description.is_empty()).then_some(r.description),
        };
        let domain = blocking(&self.service, move |s| s.promote(&r.mission_id, request)).await?;
        Ok(Response::new(domain_to(&domain)))
    }

    async fn stream_telemetry(
        &self,
        r: Request<Streaming<pb::TelemetryMessage>>,
    ) -> Result<Response<pb::TelemetryReply>, Status> {
        let principal = principal_of(&r);
        let reply =
            super::telemetry::stream_telemetry(&self.service, r.into_inner(), principal).await?;
        Ok(Response::new(reply))
    }
}

//! `travd.v1.Domains`.

use std::sync::Arc;

use tonic::{Request, Response, Status};

use super::convert::{domain_to, reference_to, sample_from, sample_to};
use crate::api::blocking;
use crate::api::grpc_proto::v1 as pb;
use crate::api::parse;
use crate::domain::{Batch, BatchKey, Owner};
use crate::service::{Service, ServiceError};

/// The Domains service.
pub struct DomainsApi {
    pub(super) service: Arc<Service>,
}

#[tonic::async_trait]
impl pb::domains_server::Domains for DomainsApi {
    async fn list_domains(
        &self,
        _: Request<pb::ListDomainsRequest>,
    ) -> Result<Response<pb::ListDomainsReply>, Status> {
        let domains = blocking(&self.service, |s| s.domains()).await?;
        Ok(Response::new(pb::ListDomainsReply {
            domains: domains
                .into_iter()
                .map(|d| pb::DomainSummary {
                    name: d.name.to_string(),
                    description: d.description,
                    n_samples: d.n_samples as u64,
                    n_anchors: d.n_anchors as u64,
                    provenance: d.provenance.unwrap_or_default(),
                    data_version: d.data_version,
                })
                .collect(),
        }))
    }

    async fn put_domain(
        &self,
        r: Request<pb::PutDomainRequest>,
    ) -> Result<Response<pb::Domain>, Status> {
        let r = r.into_inner();
        let name = parse::domain_name(&r.name)?;
        let anchors = r.anchors.into_iter().map(sample_from).collect();
        let record = blocking(&self.service, move |s| {
            s.put_domain(&name, r.description, anchors)
        })
        .await?;
        Ok(Response::new(domain_to(&record)))
    }

    async fn append_domain_samples(
        &self,
        r: Request<pb::AppendDomainSamplesRequest>,
    ) -> Result<Response<pb::IngestReply>, Status> {
        let r = r.into_inner();
        let name = parse::domain_name(&r.name)?;
        let samples: Vec<_> = r.samples.into_iter().map(sample_from).collect();
        let key = BatchKey::parse("batch_id", &r.batch_id).map_err(ServiceError::from)?;
        let batch = Batch::parse(Owner::Domain(name.as_str()), samples)
            .map_err(ServiceError::from)?
            .with_key(key);
        let ingested = blocking(&self.service, move |s| {
            s.ingest_domain_samples(&name, batch)
        })
        .await?;
        Ok(Response::new(super::convert::ingest_to(ingested)))
    }

    async fn list_domain_samples(
        &self,
        r: Request<pb::DomainRef>,
    ) -> Result<Response<pb::SampleList>, Status> {
        let name = parse::domain_name(&r.into_inner().name)?;
        let samples = blocking(&self.service, move |s| s.domain_samples(&name)).await?;
        Ok(Response::new(pb::SampleList {
            samples: samples.iter().map(sample_to).collect(),
        }))
    }

    async fn get_reference_model(
        &self,
        r: Request<pb::ReferenceModelRequest>,
    ) -> Result<Response<pb::ReferenceModel>, Status> {
        let r = r.into_inner();
        let (name, index) = (parse::domain_name(&r.name)?, parse::index(&r.index)?);
        let view = blocking(&self.service, move |s| {
            s.reference_view(&name, index, false)
        })
        .await?;
        Ok(Response::new(reference_to(&view)))
    }

    async fn delete_domain(
        &self,
        r: Request<pb::DomainRef>,
    ) -> Result<Response<pb::DeleteDomainReply>, Status> {
        let name = parse::domain_name(&r.into_inner().name)?;
        blocking(&self.service, move |s| s.delete_domain(&name)).await?;
        Ok(Response::new(pb::DeleteDomainReply {}))
    }

    async fn reference_curve(
        &self,
        r: Request<pb::ReferenceCurveRequest>,
    ) -> Result<Response<pb::ReferenceCurveReply>, Status> {
        use crate::domain::query::{
            DEFAULT_CURVE_FROM, DEFAULT_CURVE_INDEX, DEFAULT_CURVE_STEP, DEFAULT_CURVE_TO,
        };
        let r = r.into_inner();
        let name = parse::domain_name(&r.name)?;
        let index = if r.index.is_empty() {
            DEFAULT_CURVE_INDEX
        } else {
            parse::index(&r.index)?
        };
        let curve = blocking(&self.service, move |s| {
            s.reference_curve(
                &name,
                index,
                r.from.unwrap_or(DEFAULT_CURVE_FROM),
                r.to.unwrap_or(DEFAULT_CURVE_TO),
                r.step.unwrap_or(DEFAULT_CURVE_STEP),
            )
        })
        .await?;
        Ok(Response::new(pb::ReferenceCurveReply {
            domain: curve.domain.to_string(),
            index: curve.index.name().into(),
            data_version: curve.data_version,
            points: curve
                .points
                .iter()
                .map(|p| pb::ReferencePoint {
                    x: p.x.clone(),
                    mean: p.mean,
                    sd: p.sd,
                })
                .collect(),
        }))
    }

    async fn list_maps(
        &self,
        _: Request<pb::ListMapsRequest>,
    ) -> Result<Response<pb::ListMapsReply>, Status> {
        super::maps::list(&self.service).await
    }

    async fn put_map(
        &self,
        r: Request<pb::PutMapRequest>,
    ) -> Result<Response<pb::MapSummary>, Status> {
        super::maps::put(&self.service, r.into_inner()).await
    }

    async fn get_map(&self, r: Request<pb::MapRef>) -> Result<Response<pb::MapSummary>, Status> {
        super::maps::get(&self.service, r.into_inner()).await
    }

    async fn delete_map(
        &self,
        r: Request<pb::MapRef>,
    ) -> Result<Response<pb::DeleteMapReply>, Status> {
        super::maps::delete(&self.service, r.into_inner()).await
    }
}

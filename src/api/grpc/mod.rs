//! The gRPC API (tonic): `travd.v1.Domains` and `travd.v1.Missions`,
//! mirroring REST one to one, plus `grpc.health.v1` and server reflection.

mod convert;

pub use convert::{record_from, record_to, sample_from, sample_to};
mod domains;
mod missions;
mod status;
mod telemetry;

use std::sync::Arc;

use tonic::service::Routes;

use crate::api::grpc_proto::v1 as pb;
use crate::service::Service;

/// Most samples one `StreamSamples` call may carry.
pub const MAX_STREAM_SAMPLES: u64 = 1_000_000;

/// Largest gRPC message accepted (bytes).
pub const MAX_MESSAGE: usize = 16 * 1024 * 1024;

/// Every gRPC service of travd, ready to serve.
/// `shutdown` turning true ends the open WatchModel streams, so a graceful
/// stop does not wait on watchers forever.
pub async fn routes(
    service: Arc<Service>,
    shutdown: tokio::sync::watch::Receiver<bool>,
    auth: Arc<crate::api::auth::Auth>,
) -> Result<Routes, tonic_reflection::server::Error> {
    let (health_reporter, health) = tonic_health::server::health_reporter();
    health_reporter
        .set_serving::<pb::domains_server::DomainsServer<domains::DomainsApi>>()
        .await;
    health_reporter
        .set_serving::<pb::missions_server::MissionsServer<missions::MissionsApi>>()
        .await;
    let reflection_v1 = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let reflection_v1alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .build_v1alpha()?;
    let mut routes = Routes::builder();
    routes
        .add_service(health)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(
            pb::domains_server::DomainsServer::new(domains::DomainsApi {
                service: service.clone(),
            })
            .max_decoding_message_size(MAX_MESSAGE),
        )
        .add_service(
            pb::missions_server::MissionsServer::new(missions::MissionsApi { service, shutdown })
                .max_decoding_message_size(MAX_MESSAGE),
        );
    // The same middleware as REST counts calls: tonic routes are an axum router.
    let router = routes
        .routes()
        .into_axum_router()
        .layer(axum::middleware::from_fn_with_state(
            auth,
            crate::api::guard::grpc_guard,
        ))
        .layer(axum::middleware::from_fn(
            crate::api::observability::track_grpc,
        ));
    Ok(Routes::from(router))
}

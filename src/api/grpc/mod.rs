//! The gRPC API (tonic): `travd.v1.Domains` and `travd.v1.Missions`,
//! mirroring REST one to one, plus `grpc.health.v1` and server reflection.

mod convert;

pub use convert::{record_from, record_to, sample_from, sample_to};
mod domains;
mod map_layers;
mod maps;
mod missions;
mod routes;
mod sampling;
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

/// A client stream whose reads end on the stream-idle timeout, and on
/// shutdown once the grace period has passed, so an idle rover can hold
/// neither a connection nor the server's stop forever.
pub(crate) struct ClientStream<T> {
    inner: tonic::Streaming<T>,
    limits: crate::api::limits::Limits,
    shutdown: tokio::sync::watch::Receiver<bool>,
}

impl<T> ClientStream<T> {
    pub(crate) fn new(
        inner: tonic::Streaming<T>,
        limits: crate::api::limits::Limits,
        shutdown: tokio::sync::watch::Receiver<bool>,
    ) -> Self {
        Self {
            inner,
            limits,
            shutdown,
        }
    }

    /// The next message; `None` at the client's end of stream.
    pub(crate) async fn message(&mut self) -> Result<Option<T>, tonic::Status> {
        let grace = self.limits.grace;
        let idle = self.limits.stream_idle;
        let shutdown = &mut self.shutdown;
        let stopping = async move {
            let _ = shutdown.wait_for(|s| *s).await;
            tokio::time::sleep(grace).await;
        };
        tokio::select! {
            message = tokio::time::timeout(idle, self.inner.message()) => message.unwrap_or_else(|_| {
                Err(tonic::Status::deadline_exceeded(format!(
                    "no message for {} s: the stream is closed, open a new one",
                    idle.as_secs_f64()
                )))
            }),
            _ = stopping => Err(tonic::Status::unavailable(
                "the server is shutting down: reopen the stream on a running server",
            )),
        }
    }
}

/// Keeps `grpc.health.v1` truthful until shutdown: every service (and the
/// server as a whole, the empty name) is NOT_SERVING while the store cannot
/// be reached, as `/readyz` answers 503.
fn report_store_health(
    service: &Service,
    reporter: tonic_health::server::HealthReporter,
    mut shutdown: tokio::sync::watch::Receiver<bool>,
) {
    use tonic_health::ServingStatus;
    let mut store = service.store_health().watch();
    tokio::spawn(async move {
        loop {
            let status = if store.borrow_and_update().serving() {
                ServingStatus::Serving
            } else {
                ServingStatus::NotServing
            };
            for name in [
                "",
                <pb::domains_server::DomainsServer<domains::DomainsApi> as tonic::server::NamedService>::NAME,
                <pb::missions_server::MissionsServer<missions::MissionsApi> as tonic::server::NamedService>::NAME,
            ] {
                reporter.set_service_status(name, status).await;
            }
            tokio::select! {
                changed = store.changed() => if changed.is_err() { return },
                _ = shutdown.wait_for(|s| *s) => return,
            }
        }
    });
}

/// Every gRPC service of travd, ready to serve.
/// `shutdown` turning true ends the open WatchModel streams, so a graceful
/// stop does not wait on watchers forever.
pub async fn routes(
    service: Arc<Service>,
    shutdown: tokio::sync::watch::Receiver<bool>,
    auth: Arc<crate::api::auth::Auth>,
    load: Arc<crate::api::load::Load>,
) -> Result<Routes, tonic_reflection::server::Error> {
    let limits = load.limits();
    let (health_reporter, health) = tonic_health::server::health_reporter();
    health_reporter
        .set_serving::<pb::domains_server::DomainsServer<domains::DomainsApi>>()
        .await;
    health_reporter
        .set_serving::<pb::missions_server::MissionsServer<missions::MissionsApi>>()
        .await;
    report_store_health(&service, health_reporter, shutdown.clone());
    // Reflection lists every service served here, health included.
    let reflection_v1 = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let reflection_v1alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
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
            pb::missions_server::MissionsServer::new(missions::MissionsApi {
                service,
                shutdown,
                limits,
            })
            .max_decoding_message_size(MAX_MESSAGE),
        );
    // The same middleware as REST counts calls: tonic routes are an axum router.
    let router = routes
        .routes()
        .into_axum_router()
        .layer(axum::middleware::from_fn_with_state(
            load,
            crate::api::load::admit_grpc,
        ))
        .layer(axum::middleware::from_fn_with_state(
            auth,
            crate::api::guard::grpc_guard,
        ))
        .layer(axum::middleware::from_fn(
            crate::api::observability::track_grpc,
        ))
        .layer(axum::middleware::from_fn(
            crate::api::request_id::trace_grpc,
        ));
    Ok(Routes::from(router))
}

//! Wiring: store, service, background trainer and the HTTP listener, with a
//! shutdown that lets requests finish, stops training and flushes the store.

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use thiserror::Error;
use tokio::sync::watch;
use tokio::task::JoinHandle;

use crate::api::auth::Auth;
use crate::api::limits::Limits;
use crate::api::listen::{guard_incoming, serve_rest};
use crate::api::tls::{self, TlsError, TlsFiles, TlsListener};
use crate::samples::csv::parse_samples;
use crate::samples::selection::domains;
use crate::service::store_health;
use crate::service::trainer::{self, TrainerHandle};
use crate::service::{Service, ServiceError};
use crate::store::location::StoreLocation;
use crate::store::{Store, StoreError};

/// The bundled synthetic demo library (docs/evaluation.md, "The demo
/// library is synthetic").
pub const DEMO_LIBRARY: &str = include_str!("../data/demo/surfaces.csv");

/// The bundled demo map (`travd demo-data --map`), loaded with the demo
/// library as `crater_rim`.
pub const DEMO_MAP: &str = include_str!("../data/demo/crater_rim.json");

/// How to run the service.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// Where the store is: sled in a directory, or PostgreSQL.
    pub store: StoreLocation,
    /// How long a store call waits for the database before the request
    /// fails as unavailable (503).
    pub store_timeout: std::time::Duration,
    /// How long starting waits for a store it cannot reach.
    pub store_start_wait: std::time::Duration,
    /// REST listen address.
    pub http: SocketAddr,
    /// gRPC listen address.
    pub grpc: SocketAddr,
    /// Load the demo library into an empty store.
    pub demo: bool,
    /// How training shares the machine with queries: jobs at once, their
    /// threads' priority.
    pub training: crate::service::training_pool::TrainingPolicy,
    /// Operations listen address: /healthz, /readyz, /metrics, no tokens.
    pub ops: SocketAddr,
    /// API tokens; none means no access control, loopback only.
    pub tokens: Vec<crate::api::auth::TokenConfig>,
    /// Warn (log and metric) when the store grows past this many bytes.
    pub store_warn_bytes: u64,
    /// Serve REST and gRPC over TLS with these files; `None` is plaintext.
    /// The operations listener stays plaintext for probes and scrapers.
    pub tls: Option<TlsFiles>,
    /// How large sources and missions are handled, and the store's cache.
    pub capacity: Capacity,
    /// What one client may hold: connections, time, streams, queued work.
    pub limits: Limits,
}

/// What bounds the service's cost and memory as the data grows.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Capacity {
    /// Sparse sources and the target samples a retrain reads.
    pub settings: crate::service::ServiceSettings,
    /// sled's page cache, bytes.
    pub cache_bytes: u64,
}

/// How often the store's size is checked.
const STORE_CHECK: std::time::Duration = std::time::Duration::from_secs(60);

/// Logs and exports the store's size; warns past `limit`.
fn check_store_size(store: &dyn Store, limit: u64) {
    match store.size_on_disk() {
        Ok(bytes) => {
            metrics::gauge!("travd_store_bytes").set(bytes as f64);
            if bytes > limit {
                tracing::warn!(
                    bytes,
                    limit,
                    "the store is larger than store_warn_bytes: add disk or prune missions"
                );
            }
        }
        Err(e) => tracing::warn!(error = %e, "could not read the store's size"),
    }
}

impl ServeConfig {
    /// A service for tests and embedding: the embedded store in `dir`, each
    /// listener on a free loopback port, two training jobs, no tokens, no
    /// store size warning, the default capacity and limits, no demo library.
    pub fn for_tests(dir: std::path::PathBuf) -> Self {
        let any_port = SocketAddr::from(([127, 0, 0, 1], 0));
        Self {
            store: StoreLocation::Embedded(dir),
            store_timeout: crate::store::location::DEFAULT_STORE_TIMEOUT,
            store_start_wait: crate::store::location::DEFAULT_STORE_START_WAIT,
            http: any_port,
            grpc: any_port,
            demo: false,
            training: crate::service::training_pool::TrainingPolicy {
                jobs: 2,
                ..Default::default()
            },
            ops: any_port,
            tokens: Vec::new(),
            store_warn_bytes: u64::MAX,
            tls: None,
            capacity: Capacity::default(),
            limits: Limits::default(),
        }
    }

    /// The addresses actually bound: without tokens, anything not loopback
    /// is moved to 127.0.0.1 (same port), and the log says so.
    fn effective(&self, auth: &Auth) -> (SocketAddr, SocketAddr) {
        if auth.enabled() {
            return (self.http, self.grpc);
        }
        let loopback = |a: SocketAddr, what: &str| {
            if a.ip().is_loopback() {
                a
            } else {
                tracing::warn!(requested = %a, "no API tokens configured: {what} binds loopback only");
                SocketAddr::from(([127, 0, 0, 1], a.port()))
            }
        };
        (loopback(self.http, "REST"), loopback(self.grpc, "gRPC"))
    }
}

/// Why the service could not start or stopped badly.
#[derive(Debug, Error)]
pub enum AppError {
    /// The store would not open.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// Loading the demo library or the persisted models failed.
    #[error("starting the service: {0}")]
    Service(#[from] ServiceError),
    /// The access-control settings are wrong.
    #[error("access control: {0}")]
    Auth(String),
    /// The TLS certificate or key cannot be used.
    #[error(transparent)]
    Tls(#[from] TlsError),
    /// A socket could not be bound or served.
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// A started service.
pub struct RunningApp {
    /// The bound REST address (useful with port 0).
    pub http: SocketAddr,
    /// The bound gRPC address.
    pub grpc: SocketAddr,
    /// The bound operations address.
    pub ops: SocketAddr,
    shutdown: watch::Sender<bool>,
    ops_server: JoinHandle<std::io::Result<()>>,
    server: JoinHandle<std::io::Result<()>>,
    grpc_server: JoinHandle<Result<(), tonic::transport::Error>>,
    trainer: JoinHandle<()>,
    service: Arc<Service>,
    grace: std::time::Duration,
}

impl RunningApp {
    /// The service the listeners answer with, for work done in-process.
    pub fn service(&self) -> &Arc<Service> {
        &self.service
    }

    /// Stops: in-flight requests finish, training stops between models, the
    /// store is flushed.
    pub async fn stop(self) -> Result<(), AppError> {
        let _ = self.shutdown.send(true);
        let served = self.server.await.map_err(std::io::Error::other)?;
        // Streams end themselves after the grace period; this bounds what
        // tonic might still wait on (a connection that never closes).
        let mut grpc_server = self.grpc_server;
        let bound = self.grace + std::time::Duration::from_secs(2);
        let grpc_served = match tokio::time::timeout(bound, &mut grpc_server).await {
            Ok(joined) => joined.map_err(std::io::Error::other)?,
            Err(_) => {
                tracing::warn!("gRPC connections still open after the grace period: closing them");
                grpc_server.abort();
                Ok(())
            }
        };
        let _ = self.trainer.await;
        let ops_served = self.ops_server.await.map_err(std::io::Error::other)?;
        self.service.store().flush()?;
        ops_served?;
        served?;
        grpc_served.map_err(std::io::Error::other)?;
        Ok(())
    }
}

/// Loads the demo library if the store has no domain; never touches a
/// store that has data.
/// Puts every domain of `samples` into the library, its anchors and its
/// measured samples, each described as `description`.
pub fn load_library(
    service: &Service,
    samples: &[crate::samples::Sample],
    description: &str,
) -> Result<(), ServiceError> {
    for domain in domains(samples) {
        let (anchors, measured): (Vec<_>, Vec<_>) = samples
            .iter()
            .filter(|s| s.domain == domain)
            .cloned()
            .partition(|s| s.anchor);
        let name = crate::domain::DomainName::parse("domain", &domain)?;
        service.put_domain(&name, description.into(), anchors)?;
        let batch = crate::domain::Batch::parse(crate::domain::Owner::Domain(&domain), measured)?;
        service.ingest_domain_samples(&name, batch)?;
    }
    Ok(())
}

fn load_demo(service: &Service) -> Result<(), AppError> {
    if !service.domains()?.is_empty() {
        tracing::info!("store has data: the demo library is not loaded");
        return Ok(());
    }
    let samples = parse_samples(DEMO_LIBRARY).map_err(ServiceError::Samples)?;
    load_library(
        service,
        &samples,
        "synthetic demo surface (travd demo-data)",
    )?;
    let map: crate::demo::map::DemoMap = serde_json::from_str(DEMO_MAP)
        .map_err(|e| ServiceError::Internal(format!("the bundled demo map: {e}")))?;
    let name = crate::domain::MapName::parse("name", "crater_rim").map_err(ServiceError::from)?;
    service.put_map(map.draft().parse(name).map_err(ServiceError::from)?)?;
    tracing::info!(
        domains = service.domains()?.len(),
        "demo library and map loaded"
    );
    Ok(())
}

/// Opens the store and the service over it, loads the demo library when
/// asked, and restores the persisted models.
async fn open_service(
    config: &ServeConfig,
) -> Result<
    (
        Arc<Service>,
        tokio::sync::mpsc::UnboundedReceiver<trainer::Job>,
    ),
    AppError,
> {
    let cache = match config.capacity.cache_bytes {
        0 => crate::store::sled_store::DEFAULT_CACHE_BYTES,
        bytes => bytes,
    };
    let location = config.store.clone();
    let (timeout, start_wait) = (config.store_timeout, config.store_start_wait);
    let store = tokio::task::spawn_blocking(move || {
        location.open_when_reachable(cache, timeout, start_wait)
    })
    .await
    .map_err(std::io::Error::other)??;
    // Installed before anything records a metric.
    let _ = crate::api::observability::prometheus();
    let (handle, rx) = TrainerHandle::channel();
    let service = Arc::new(Service::with_settings(
        store,
        handle,
        config.capacity.settings,
    ));
    let svc = service.clone();
    let demo = config.demo;
    tokio::task::spawn_blocking(move || {
        if demo {
            load_demo(&svc)?;
        }
        // Persisted models answer at once; what is stale is queued.
        svc.restore().map_err(AppError::Service)
    })
    .await
    .map_err(std::io::Error::other)??;
    Ok((service, rx))
}

/// Checks the store's size now and every [`STORE_CHECK`] until shutdown.
fn watch_store_size(service: &Arc<Service>, limit: u64, mut stop: watch::Receiver<bool>) {
    check_store_size(service.store().as_ref(), limit);
    let svc = service.clone();
    tokio::spawn(async move {
        loop {
            tokio::select! {
                _ = tokio::time::sleep(STORE_CHECK) => {}
                _ = stop.wait_for(|s| *s) => return,
            }
            let svc = svc.clone();
            let _ =
                tokio::task::spawn_blocking(move || check_store_size(svc.store().as_ref(), limit))
                    .await;
        }
    });
}

/// Probes the store every [`store_health::PROBE_EVERY`] until shutdown, one
/// probe at a time; one without an answer within twice `timeout` counts
/// as unreachable.
fn probe_store(service: &Arc<Service>, timeout: std::time::Duration, stop: watch::Receiver<bool>) {
    let svc = service.clone();
    every(store_health::PROBE_EVERY, stop, move || {
        let svc = svc.clone();
        async move {
            let probing = svc.clone();
            let mut probe = tokio::task::spawn_blocking(move || probing.store().reachable());
            let answer = match tokio::time::timeout(timeout * 2, &mut probe).await {
                Ok(Ok(answer)) => answer,
                Ok(Err(e)) => Err(StoreError::Backend(format!("the store probe failed: {e}"))),
                Err(_) => {
                    svc.store_health()
                        .probed(&Err(StoreError::Unavailable(format!(
                            "no answer within {:.1} s",
                            (timeout * 2).as_secs_f64()
                        ))));
                    let _ = probe.await;
                    return;
                }
            };
            svc.store_health().probed(&answer);
        }
    });
}

/// How often the metric histograms are drained into their buckets.
const METRICS_UPKEEP: std::time::Duration = std::time::Duration::from_secs(5);

/// Runs `work` every `period` until shutdown.
fn every<F, Fut>(period: std::time::Duration, mut stop: watch::Receiver<bool>, mut work: F)
where
    F: FnMut() -> Fut + Send + 'static,
    Fut: std::future::Future<Output = ()> + Send,
{
    tokio::spawn(async move {
        loop {
            tokio::select! {
                _ = tokio::time::sleep(period) => {}
                _ = stop.wait_for(|s| *s) => return,
            }
            work().await;
        }
    });
}

/// Drains the histograms every [`METRICS_UPKEEP`]: the recorder keeps each
/// observation until then, so without it memory grows with every request
/// between two scrapes.
fn metrics_upkeep(stop: watch::Receiver<bool>) {
    every(METRICS_UPKEEP, stop, || async {
        if let Some(handle) = crate::api::observability::prometheus() {
            handle.run_upkeep();
        }
    });
}

/// Hands the allocator's free pages back to the kernel each
/// [`crate::memory::TRIM_EVERY`], on a blocking thread: a trim walks every
/// arena under its lock.
fn memory_upkeep(stop: watch::Receiver<bool>) {
    every(crate::memory::TRIM_EVERY, stop, || async {
        let _ = tokio::task::spawn_blocking(crate::memory::release_free_pages).await;
    });
}

/// How often a replica on a shared store looks for jobs no live replica
/// holds (a lost replica's is there once its lease runs out).
const ORPHAN_SWEEP: std::time::Duration = std::time::Duration::from_secs(1);

/// On a store other replicas share: takes in their models and samples, and
/// picks up the jobs none holds. Nothing to do on the embedded store.
fn join_replicas(service: &Arc<Service>, stop: watch::Receiver<bool>) -> Result<(), AppError> {
    if !service.store().shared() {
        return Ok(());
    }
    service.follow_store().map_err(AppError::Service)?;
    let svc = service.clone();
    every(ORPHAN_SWEEP, stop, move || {
        let svc = svc.clone();
        async move {
            let swept = tokio::task::spawn_blocking(move || svc.adopt_orphaned_jobs()).await;
            if let Ok(Err(e)) = swept {
                tracing::warn!(error = %e, "could not look for orphaned jobs");
            }
        }
    });
    Ok(())
}

/// The configured tokens, and a log line saying whether access control is on.
fn access_control(config: &ServeConfig) -> Result<Arc<Auth>, AppError> {
    let auth = Arc::new(Auth::new(&config.tokens).map_err(AppError::Auth)?);
    if auth.enabled() {
        tracing::info!(
            tokens = config.tokens.len(),
            "access control on: every API request needs a bearer token"
        );
    } else {
        tracing::warn!(
            "no API tokens configured: access control is off, so REST and gRPC bind loopback only"
        );
    }
    Ok(auth)
}

/// Sets TCP_NODELAY: small replies must not wait for a delayed ACK (Nagle).
fn no_delay(tcp: &tokio::net::TcpStream) {
    if let Err(e) = tcp.set_nodelay(true) {
        tracing::debug!(error = %e, "TCP_NODELAY not set");
    }
}

/// The REST and gRPC servers on their bound listeners, over TLS when
/// configured.
type Servers = (
    JoinHandle<std::io::Result<()>>,
    JoinHandle<Result<(), tonic::transport::Error>>,
);

async fn serve_api(
    config: &ServeConfig,
    service: &Arc<Service>,
    auth: Arc<Auth>,
    shutdown: watch::Receiver<bool>,
) -> Result<(SocketAddr, SocketAddr, Servers), AppError> {
    let (http_addr, grpc_addr) = config.effective(&auth);
    // Both configurations are built before anything binds: a bad pair
    // fails the start, not the first connection.
    let tls_configs = match &config.tls {
        Some(files) => Some((
            tls::server_config(files, tls::REST_ALPN)?,
            tls::server_config(files, tls::GRPC_ALPN)?,
        )),
        None => None,
    };
    let listener = crate::api::listen::bind("REST", http_addr)?;
    let http = listener.local_addr()?;
    let load = crate::api::load::Load::new(config.limits);
    let router = crate::api::rest::router(
        service.clone(),
        auth.clone(),
        shutdown.clone(),
        load.clone(),
    );
    let grpc_listener = crate::api::listen::bind("gRPC", grpc_addr)?;
    let grpc = grpc_listener.local_addr()?;
    let grpc_routes = crate::api::grpc::routes(service.clone(), shutdown.clone(), auth, load)
        .await
        .map_err(std::io::Error::other)?;
    let servers = match tls_configs {
        Some((rest_tls, grpc_tls)) => (
            tokio::spawn(serve_rest(
                TlsListener::new(listener, rest_tls)?,
                router,
                config.limits,
                shutdown.clone(),
            )),
            tokio::spawn(serve_grpc(
                guard_incoming(
                    TlsListener::new(grpc_listener, grpc_tls)?.into_stream(),
                    config.limits,
                ),
                grpc_routes,
                config.limits,
                shutdown,
            )),
        ),
        None => {
            use axum::serve::ListenerExt;
            let listener = listener.tap_io(|tcp| no_delay(tcp));
            let incoming = tokio_stream::StreamExt::map(
                tokio_stream::wrappers::TcpListenerStream::new(grpc_listener),
                |stream| stream.inspect(no_delay),
            );
            (
                tokio::spawn(serve_rest(
                    listener,
                    router,
                    config.limits,
                    shutdown.clone(),
                )),
                tokio::spawn(serve_grpc(
                    guard_incoming(incoming, config.limits),
                    grpc_routes,
                    config.limits,
                    shutdown,
                )),
            )
        }
    };
    Ok((http, grpc, servers))
}

/// Opens the store, starts the trainer and the listeners.
pub async fn start(config: &ServeConfig) -> Result<RunningApp, AppError> {
    let (service, jobs) = open_service(config).await?;
    let (shutdown, shutdown_rx) = watch::channel(false);
    watch_store_size(&service, config.store_warn_bytes, shutdown_rx.clone());
    probe_store(&service, config.store_timeout, shutdown_rx.clone());
    metrics_upkeep(shutdown_rx.clone());
    memory_upkeep(shutdown_rx.clone());
    join_replicas(&service, shutdown_rx.clone())?;
    let pool = crate::service::training_pool::TrainingPool::start(config.training)?;
    let trainer = tokio::spawn(trainer::run(
        service.clone(),
        jobs,
        shutdown_rx.clone(),
        pool,
        config.training,
    ));
    let auth = access_control(config)?;
    let (http, grpc, (server, grpc_server)) =
        serve_api(config, &service, auth.clone(), shutdown_rx.clone()).await?;
    // Bound last: once /healthz answers, REST and gRPC are bound, and a
    // start that cannot bind them has exited before answering it.
    let ops_listener = crate::api::listen::bind("ops", config.ops)?;
    let ops = ops_listener.local_addr()?;
    let ops_server = tokio::spawn(serve_rest(
        ops_listener,
        crate::api::rest::ops_router(
            service.clone(),
            crate::api::rest::backup::BackupAccess {
                auth,
                loopback: ops.ip().is_loopback(),
            },
        ),
        config.limits,
        shutdown_rx,
    ));
    let transport = if config.tls.is_some() {
        "TLS"
    } else {
        "plaintext"
    };
    tracing::info!(%http, %grpc, %ops, transport, store = %config.store, "travd serving REST, gRPC and operations");
    Ok(RunningApp {
        http,
        grpc,
        ops,
        shutdown,
        ops_server,
        server,
        grpc_server,
        trainer,
        service,
        grace: config.limits.grace,
    })
}

/// Serves the gRPC routes on `incoming` connections until shutdown.
async fn serve_grpc<S, IO>(
    incoming: S,
    routes: tonic::service::Routes,
    limits: Limits,
    mut stop: watch::Receiver<bool>,
) -> Result<(), tonic::transport::Error>
where
    S: tokio_stream::Stream<Item = std::io::Result<IO>> + Send + 'static,
    IO: tonic::transport::server::Connected
        + tokio::io::AsyncRead
        + tokio::io::AsyncWrite
        + Unpin
        + Send
        + 'static,
{
    tonic::transport::Server::builder()
        .max_concurrent_streams(limits.max_streams)
        .http2_keepalive_interval(Some(limits.keepalive))
        .http2_keepalive_timeout(Some(limits.keepalive))
        .add_routes(routes)
        .serve_with_incoming_shutdown(incoming, async move {
            let _ = stop.wait_for(|s| *s).await;
        })
        .await
}

/// Runs until `signal` completes, then stops cleanly.
pub async fn serve_until(
    config: &ServeConfig,
    signal: impl Future<Output = ()>,
) -> Result<(), AppError> {
    let app = start(config).await?;
    signal.await;
    tracing::info!("shutting down");
    app.stop().await
}

/// Completes on ctrl-c or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}

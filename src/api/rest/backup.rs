//! `GET /backup` on the operations port: a consistent snapshot of the
//! embedded store as one stream, which `travd backup --to DIR` keeps
//! (format: `store::backup`). With API tokens configured it needs the
//! `admin` scope; without them only a loopback operations port serves it.

use std::sync::Arc;

use axum::body::{Body, Bytes};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::error::ApiError;
use crate::api::auth::{Auth, Need};
use crate::service::{Service, ServiceError};

/// Bytes the snapshot is sent in.
const CHUNK: usize = 1 << 16;

/// Who may ask for a backup on this operations port.
#[derive(Clone)]
pub struct BackupAccess {
    /// The API's tokens.
    pub auth: Arc<Auth>,
    /// The operations port listens on loopback only.
    pub loopback: bool,
}

impl BackupAccess {
    fn check(&self, headers: &HeaderMap) -> Result<(), ServiceError> {
        if self.auth.enabled() {
            let token = headers
                .get(header::AUTHORIZATION)
                .and_then(|v| v.to_str().ok());
            return Ok(self
                .auth
                .authenticate(token)
                .and_then(|p| p.require(&Need::Admin))?);
        }
        if self.loopback {
            return Ok(());
        }
        Err(ServiceError::Forbidden(
            "a backup holds every record: without API tokens it is served on a loopback operations address only".into(),
        ))
    }
}

/// The snapshot as `application/octet-stream`; 409 on a store backed up
/// with its database's own tools.
pub async fn backup(service: Arc<Service>, access: BackupAccess, headers: HeaderMap) -> Response {
    if let Err(e) = access.check(&headers) {
        return ApiError(e).into_response();
    }
    let (chunks, body) = tokio::sync::mpsc::channel::<Result<Bytes, std::io::Error>>(8);
    let (started, first) = tokio::sync::oneshot::channel();
    tokio::task::spawn_blocking(move || {
        let mut out = ChannelWriter {
            chunks,
            started: Some(started),
            pending: Vec::with_capacity(CHUNK),
        };
        match service.backup(&mut out) {
            Ok(entries) => {
                if out.send_pending().is_ok() {
                    tracing::info!(entries, "backup sent");
                }
            }
            Err(e) => match out.started.take() {
                Some(started) => {
                    let _ = started.send(Err(e));
                }
                None => {
                    tracing::error!(error = %e, "the backup failed while it was sent");
                    let _ = out
                        .chunks
                        .blocking_send(Err(std::io::Error::other(e.to_string())));
                }
            },
        }
    });
    match first.await {
        Ok(Ok(())) => (
            StatusCode::OK,
            [(header::CONTENT_TYPE, "application/octet-stream")],
            Body::from_stream(tokio_stream::wrappers::ReceiverStream::new(body)),
        )
            .into_response(),
        Ok(Err(e)) => ApiError(e).into_response(),
        Err(_) => {
            ApiError(ServiceError::Internal("the backup task stopped".into())).into_response()
        }
    }
}

/// Hands what the snapshot writes to the response body in chunks; the
/// first chunk tells the handler the snapshot began. A client that goes
/// away fails the next write, which ends the snapshot (and frees the
/// store's writes).
struct ChannelWriter {
    chunks: tokio::sync::mpsc::Sender<Result<Bytes, std::io::Error>>,
    started: Option<tokio::sync::oneshot::Sender<Result<(), ServiceError>>>,
    pending: Vec<u8>,
}

impl ChannelWriter {
    fn send_pending(&mut self) -> std::io::Result<()> {
        if let Some(started) = self.started.take() {
            let _ = started.send(Ok(()));
        }
        let chunk = Bytes::from(std::mem::replace(
            &mut self.pending,
            Vec::with_capacity(CHUNK),
        ));
        self.chunks.blocking_send(Ok(chunk)).map_err(|_| {
            std::io::Error::new(std::io::ErrorKind::BrokenPipe, "the client went away")
        })
    }
}

impl std::io::Write for ChannelWriter {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        self.pending.extend_from_slice(bytes);
        if self.pending.len() >= CHUNK {
            self.send_pending()?;
        }
        Ok(bytes.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

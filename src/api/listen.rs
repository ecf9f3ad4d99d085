//! The accept loops of both listeners, with the connection limits of
//! [`Limits`]: at most `max_connections` open, a deadline for the first
//! bytes, hyper's header read timeout, HTTP/2 stream and keepalive limits,
//! and a graceful stop bounded by the grace period.

use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};

use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::sync::{OwnedSemaphorePermit, Semaphore, watch};
use tokio::task::JoinSet;
use tokio::time::Sleep;
use tower_service::Service as _;

use super::limits::Limits;

/// Pending connections the kernel holds for a listener before it drops
/// SYNs (std's 128 makes a burst of clients wait a second for a retry).
const BACKLOG: u32 = 4096;

/// A listener on `addr` with a [`BACKLOG`]-deep accept queue; a failure
/// names the listener (`REST`, `gRPC`, `ops`) and the address.
pub fn bind(
    listener: &'static str,
    addr: std::net::SocketAddr,
) -> std::io::Result<tokio::net::TcpListener> {
    let bound = || {
        let socket = if addr.is_ipv4() {
            tokio::net::TcpSocket::new_v4()?
        } else {
            tokio::net::TcpSocket::new_v6()?
        };
        socket.set_reuseaddr(true)?;
        socket.bind(addr)?;
        socket.listen(BACKLOG)
    };
    bound().map_err(|e| {
        std::io::Error::new(
            e.kind(),
            format!("the {listener} listener cannot listen on {addr}: {e}"),
        )
    })
}

/// An HTTP/2 client sends its 24-byte preface and a 9-byte SETTINGS frame
/// header before anything else; a connection that has not within the
/// header timeout is stalled.
pub const GRPC_OPENING_BYTES: usize = 24 + 9;

/// A connection that holds one of the listener's permits while open and is
/// closed if its first `opening` bytes do not arrive by the deadline.
pub struct Guarded<IO> {
    io: IO,
    listener: &'static str,
    _permit: OwnedSemaphorePermit,
    opening: usize,
    deadline: Option<Pin<Box<Sleep>>>,
}

impl<IO> Guarded<IO> {
    fn new(
        io: IO,
        listener: &'static str,
        permit: OwnedSemaphorePermit,
        opening: usize,
        limits: &Limits,
    ) -> Self {
        metrics::gauge!("travd_connections_open", "listener" => listener).increment(1.0);
        Self {
            io,
            listener,
            _permit: permit,
            opening,
            deadline: Some(Box::pin(tokio::time::sleep(limits.header_timeout))),
        }
    }
}

impl<IO> Drop for Guarded<IO> {
    fn drop(&mut self) {
        metrics::gauge!("travd_connections_open", "listener" => self.listener).decrement(1.0);
    }
}

impl<IO: AsyncRead + Unpin> AsyncRead for Guarded<IO> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        let this = &mut *self;
        match Pin::new(&mut this.io).poll_read(cx, buf) {
            Poll::Ready(result) => {
                let read = buf.filled().len() - before;
                this.opening = this.opening.saturating_sub(read);
                if this.opening == 0 || read == 0 {
                    this.deadline = None;
                }
                Poll::Ready(result)
            }
            Poll::Pending => {
                let expired = this
                    .deadline
                    .as_mut()
                    .is_some_and(|deadline| deadline.as_mut().poll(cx).is_ready());
                if expired {
                    metrics::counter!("travd_connections_timed_out_total").increment(1);
                    Poll::Ready(Err(std::io::ErrorKind::TimedOut.into()))
                } else {
                    Poll::Pending
                }
            }
        }
    }
}

impl<IO: AsyncWrite + Unpin> AsyncWrite for Guarded<IO> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.io).poll_write(cx, buf)
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_flush(cx)
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_shutdown(cx)
    }
    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.io).poll_write_vectored(cx, bufs)
    }
    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }
}

impl<IO: tonic::transport::server::Connected> tonic::transport::server::Connected for Guarded<IO> {
    type ConnectInfo = IO::ConnectInfo;
    fn connect_info(&self) -> Self::ConnectInfo {
        self.io.connect_info()
    }
}

/// The gRPC listener's connections, each [`Guarded`]: past
/// `max_connections` no more are accepted until one closes.
pub fn guard_incoming<S, IO>(
    incoming: S,
    limits: Limits,
) -> impl tokio_stream::Stream<Item = std::io::Result<Guarded<IO>>>
where
    S: tokio_stream::Stream<Item = std::io::Result<IO>> + Send + 'static,
    IO: Send + 'static,
{
    let permits = Arc::new(Semaphore::new(limits.max_connections));
    let (tx, rx) = tokio::sync::mpsc::channel(1);
    tokio::spawn(async move {
        let mut incoming = std::pin::pin!(incoming);
        loop {
            let Ok(permit) = permits.clone().acquire_owned().await else {
                return;
            };
            let Some(next) = tokio_stream::StreamExt::next(&mut incoming).await else {
                return;
            };
            let next = next.map(|io| Guarded::new(io, "grpc", permit, GRPC_OPENING_BYTES, &limits));
            if tx.send(next).await.is_err() {
                return;
            }
        }
    });
    tokio_stream::wrappers::ReceiverStream::new(rx)
}

/// The HTTP/1 and HTTP/2 settings of the REST listener.
fn rest_builder(limits: &Limits) -> auto::Builder<TokioExecutor> {
    let mut builder = auto::Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        .header_read_timeout(limits.header_timeout)
        .keep_alive(true);
    builder
        .http2()
        .timer(TokioTimer::new())
        .max_concurrent_streams(limits.max_streams)
        .keep_alive_interval(limits.keepalive)
        .keep_alive_timeout(limits.keepalive);
    builder
}

/// Serves `router` on `listener` until `stop`, then lets open requests
/// finish for at most the grace period and closes what is left.
pub async fn serve_rest<L>(
    mut listener: L,
    router: axum::Router,
    limits: Limits,
    mut stop: watch::Receiver<bool>,
) -> std::io::Result<()>
where
    L: axum::serve::Listener,
{
    let builder = Arc::new(rest_builder(&limits));
    let permits = Arc::new(Semaphore::new(limits.max_connections));
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    let mut connections = JoinSet::new();
    loop {
        while connections.try_join_next().is_some() {}
        // Past the limit no connection is accepted: the kernel's backlog
        // holds them until one closes.
        let next = async {
            let permit = permits.clone().acquire_owned().await.ok()?;
            let (io, _) = listener.accept().await;
            Some((io, permit))
        };
        let accepted = tokio::select! {
            accepted = next => accepted,
            _ = stop.wait_for(|s| *s) => None,
        };
        let Some((io, permit)) = accepted else { break };
        let io = TokioIo::new(Guarded::new(io, "rest", permit, 1, &limits));
        let router = router.clone();
        let service =
            hyper::service::service_fn(move |request: hyper::Request<hyper::body::Incoming>| {
                router.clone().call(request.map(axum::body::Body::new))
            });
        let connection = builder
            .serve_connection_with_upgrades(io, service)
            .into_owned();
        let connection = graceful.watch(connection);
        connections.spawn(async move {
            if let Err(e) = connection.await {
                tracing::debug!(error = %e, "REST connection ended with an error");
            }
        });
    }
    drop(listener);
    if tokio::time::timeout(limits.grace, graceful.shutdown())
        .await
        .is_err()
    {
        tracing::warn!(
            open = connections.len(),
            grace_s = limits.grace.as_secs_f64(),
            "REST connections still open after the grace period: closing them"
        );
    }
    connections.abort_all();
    Ok(())
}

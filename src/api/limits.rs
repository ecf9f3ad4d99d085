//! What one client may hold of the service: connections, time, streams and
//! queued work. Every default is declared here once; `travd serve` reads
//! overrides from flags, the environment or the `[limits]` table.

use std::time::Duration;

/// Most open connections per listener (REST and gRPC each).
pub const DEFAULT_MAX_CONNECTIONS: usize = 1024;
/// A connection must send a complete request header (HTTP/1) or the HTTP/2
/// preface within this; an idle HTTP/1 keep-alive connection is closed after it.
pub const DEFAULT_HEADER_TIMEOUT: Duration = Duration::from_secs(20);
/// Longest one unary call or REST request may run before it is answered
/// 503 / DEADLINE_EXCEEDED.
pub const DEFAULT_CALL_TIMEOUT: Duration = Duration::from_secs(60);
/// Longest a client stream (`StreamSamples`, `StreamTelemetry`) may go
/// without a message.
pub const DEFAULT_STREAM_IDLE: Duration = Duration::from_secs(300);
/// How long shutdown waits for open requests and streams.
pub const DEFAULT_GRACE: Duration = Duration::from_secs(10);
/// Most concurrent HTTP/2 streams (calls) on one connection.
pub const DEFAULT_MAX_STREAMS: u32 = 128;
/// HTTP/2 keepalive ping interval; a peer that does not answer within the
/// same time again is dropped.
pub const DEFAULT_KEEPALIVE: Duration = Duration::from_secs(30);
/// Most requests waiting for or running on the blocking pool; past it the
/// service answers 503 with `Retry-After` (gRPC UNAVAILABLE).
pub const DEFAULT_MAX_QUEUED: usize = 512;

/// The limits in force (see the `DEFAULT_` constants for each).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// See [`DEFAULT_MAX_CONNECTIONS`].
    pub max_connections: usize,
    /// See [`DEFAULT_HEADER_TIMEOUT`].
    pub header_timeout: Duration,
    /// See [`DEFAULT_CALL_TIMEOUT`].
    pub call_timeout: Duration,
    /// See [`DEFAULT_STREAM_IDLE`].
    pub stream_idle: Duration,
    /// See [`DEFAULT_GRACE`].
    pub grace: Duration,
    /// See [`DEFAULT_MAX_STREAMS`].
    pub max_streams: u32,
    /// See [`DEFAULT_KEEPALIVE`].
    pub keepalive: Duration,
    /// See [`DEFAULT_MAX_QUEUED`].
    pub max_queued: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_connections: DEFAULT_MAX_CONNECTIONS,
            header_timeout: DEFAULT_HEADER_TIMEOUT,
            call_timeout: DEFAULT_CALL_TIMEOUT,
            stream_idle: DEFAULT_STREAM_IDLE,
            grace: DEFAULT_GRACE,
            max_streams: DEFAULT_MAX_STREAMS,
            keepalive: DEFAULT_KEEPALIVE,
            max_queued: DEFAULT_MAX_QUEUED,
        }
    }
}

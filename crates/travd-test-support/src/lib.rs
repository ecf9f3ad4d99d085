//! What travd's test binaries and benchmarks share: scratch directories
//! removed when dropped, the real `travd` binary as a child process, and a
//! reader of server-sent event streams.

pub mod scratch;
pub mod server;
pub mod sse;

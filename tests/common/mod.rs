//! What the suites share: the real binary as a child process, scratch
//! directories, and a reader for server-sent events.

pub mod client;
pub mod server;
pub mod sse;

pub use server::scratch;

//! What travd's test binaries and benchmarks share: scratch directories
//! removed when dropped, the real `travd` binary as a child process, a
//! reader of server-sent event streams, a TCP proxy whose link a test can
//! cut, slow down and restore, the check that a sample page is whole, and a rover posting batches back to
//! back.

pub mod fault_proxy;
pub mod pages;
pub mod rover;
pub mod scratch;
pub mod server;
pub mod sse;

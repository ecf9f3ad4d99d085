//! What travd's test binaries and benchmarks share: scratch directories
//! removed when dropped, the real `travd` binary as a child process, a
//! reader of server-sent event streams, a TCP proxy whose link a test can
//! cut, slow down and restore, and the check that a sample page is whole.

pub mod fault_proxy;
pub mod pages;
pub mod scratch;
pub mod server;
pub mod sse;

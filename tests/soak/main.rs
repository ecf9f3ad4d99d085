//! The soak (`soak.rs`) in a test binary of its own, so that it runs
//! alone after the integration suites: it judges the heap at rest per
//! batch stored, and sharing the cores with the other suites' servers
//! cost it a third of its batches (2,916 instead of some 4,300) while the
//! store's growth stayed, which failed it (+3,584 bytes per batch,
//! allowed 2,048 plus 2% of the level).

#[allow(dead_code, unused_imports)]
#[path = "../common/mod.rs"]
mod common;

mod soak;

use common::client::{grpc_channel, send};

//! Code generated from `proto/travd/v1/*.proto` by `build.rs`.
#![allow(missing_docs, clippy::all, clippy::pedantic)]

/// Package `travd.v1`.
pub mod v1 {
    tonic::include_proto!("travd.v1");

    /// Encoded descriptor set, for server reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        tonic::include_file_descriptor_set!("travd_v1_descriptor");
}

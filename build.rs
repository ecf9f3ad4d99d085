//! Compiles `proto/travd/v1/*.proto` with protox (pure Rust: no system
//! protoc), generates the tonic services, and writes the encoded descriptor
//! set for server reflection.

use std::path::PathBuf;

use prost::Message;

const PROTOS: [&str; 3] = [
    "proto/travd/v1/samples.proto",
    "proto/travd/v1/domains.proto",
    "proto/travd/v1/missions.proto",
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    for p in PROTOS {
        println!("cargo:rerun-if-changed={p}");
    }
    let fds = protox::Compiler::new(["proto"])?
        .include_imports(true)
        .include_source_info(true)
        .open_files(PROTOS)?
        .file_descriptor_set();
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("travd_v1_descriptor.bin"), fds.encode_to_vec())?;
    tonic_prost_build::configure().compile_fds(fds)?;
    Ok(())
}

//! Compiles `schemas/**/*.proto` with protox (pure Rust, no `protoc`) and prost-build.
//!
//! Two outputs land in `OUT_DIR`:
//! - `stagecal.v1.rs`: the prost message types;
//! - `stagecal_v1.fds`: the encoded `FileDescriptorSet` that every recording embeds as
//!   the schema of its `/daq/*` channels.

use prost::Message;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let proto = "schemas/stagecal/v1/sample_block.proto";
    println!("cargo:rerun-if-changed={proto}");
    println!("cargo:rerun-if-changed=schemas");
    let mut fds = protox::compile([proto], ["schemas"])?;
    // Source info makes the set larger and is not needed to decode; strip it so the
    // embedded schema is small and independent of comment edits.
    for file in &mut fds.file {
        file.source_code_info = None;
    }
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("stagecal_v1.fds"), fds.encode_to_vec())?;
    prost_build::Config::new().compile_fds(fds)?;
    Ok(())
}

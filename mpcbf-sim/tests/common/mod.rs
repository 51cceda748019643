//! Helpers the lab's integration tests share. Each test file compiles its
//! own copy and uses what it needs.
#![allow(dead_code)]

use std::path::PathBuf;

/// The workspace root.
pub fn root() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the crate sits in the workspace")
        .to_path_buf()
}

/// A spec from `specs/` compiled with its committed certificate, verified
/// (never synthesized).
pub fn load(name: &str) -> mpcbf_codegen::Compiled {
    let spec = root().join(format!("specs/{name}.mpcbf"));
    mpcbf_codegen::compile_committed(&spec).unwrap()
}

/// A freshly synthesized certificate, compiled (lowered and routed).
pub fn synthesized(
    p: mpcbf_dsl::Problem,
    cert: mpcbf_codegen::certify::certificate::Verified<
        mpcbf_codegen::certify::certificate::Certificate,
    >,
) -> mpcbf_codegen::Compiled {
    let provenance = mpcbf_codegen::Provenance::Synthesized {
        replaced_stale: false,
    };
    mpcbf_codegen::Compiled::new(p, cert, provenance, Vec::new())
}

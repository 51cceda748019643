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

/// `p` with a freshly synthesized certificate, compiled (lowered and
/// routed), whatever is committed beside its spec.
pub fn synthesized(p: mpcbf_dsl::Problem) -> mpcbf_codegen::Compiled {
    mpcbf_codegen::compile(p, None, &mpcbf_codegen::SynthOptions::default()).unwrap()
}

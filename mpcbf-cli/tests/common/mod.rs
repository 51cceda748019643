//! Helpers the CLI's integration tests share. Each test file compiles
//! its own copy and uses what it needs.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// The workspace root, where the tests run the binary.
pub fn root() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the crate sits in the workspace")
        .to_path_buf()
}

/// Runs `mpcbf-gen` from the workspace root.
pub fn mpcbf_gen(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mpcbf-gen"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("mpcbf-gen runs")
}

/// Builds the generated crate in `dir` offline with warnings denied, into
/// the target directory `target`.
pub fn build_offline(dir: &std::path::Path, target: &std::path::Path) -> Output {
    Command::new(env!("CARGO"))
        .args(["build", "--offline", "--quiet"])
        .current_dir(dir)
        .env("RUSTFLAGS", "-Dwarnings")
        .env("CARGO_TARGET_DIR", target)
        .output()
        .expect("cargo runs")
}

/// A spec from `specs/` compiled with its committed certificate, verified
/// (never synthesized).
pub fn load(name: &str) -> mpcbf_codegen::Compiled {
    let spec = root().join(format!("specs/{name}.mpcbf"));
    mpcbf_codegen::compile_committed(&spec).unwrap()
}

/// The JSON a successful run printed (its stderr in the panic otherwise).
pub fn json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

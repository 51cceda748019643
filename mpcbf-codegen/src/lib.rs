//! # mpcbf-codegen
//!
//! The build-time compiler. It reads a spec through `mpcbf-dsl` and will
//! lower, synthesize, verify and emit controller crates; the `mpcbf-gen`
//! binary and the build.rs builder are thin front doors over this crate.
#![deny(missing_docs)]

pub mod report;

pub use mpcbf_dsl::{Diagnostics, Problem};

/// Reads and validates a spec file. The file name in diagnostics is the
/// path as given, so messages point where the user looked.
pub fn load(path: &std::path::Path) -> Result<Problem, LoadError> {
    let source =
        std::fs::read_to_string(path).map_err(|e| LoadError::Io(path.display().to_string(), e))?;
    mpcbf_dsl::compile(&source, &path.display().to_string()).map_err(LoadError::Spec)
}

/// Why a spec could not be loaded.
#[derive(Debug)]
pub enum LoadError {
    /// The file could not be read.
    Io(String, std::io::Error),
    /// The spec has errors.
    Spec(Diagnostics),
}

impl std::fmt::Display for LoadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LoadError::Io(p, e) => write!(f, "error: cannot read `{p}`: {e}"),
            LoadError::Spec(d) => write!(f, "{d}"),
        }
    }
}

impl std::error::Error for LoadError {}

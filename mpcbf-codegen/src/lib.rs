//! # mpcbf-codegen
//!
//! The build-time compiler. It reads a spec through `mpcbf-dsl` and will
//! lowers, synthesizes and verifies invariant sets, and will emit controller
//! crates; the `mpcbf-gen` binary and the build.rs builder are thin front
//! doors over this crate.
//!
//! - [`synth`]: SOS/LMI synthesis on Clarabel (feature `solver`);
//! - [`verify`]: the pure-Rust gate every certificate must pass;
//! - [`certificate`]: the certificate format and the `Verified` marker.
#![deny(missing_docs)]
// Numerical checks are written `!(margin > MIN)` on purpose: a NaN margin
// must fail the check, and the negated form makes that explicit.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod builder;
pub mod certificate;
pub mod emit;
pub mod interp;
pub mod plot;
pub mod quadratic;
#[cfg(feature = "solver")]
pub mod reference;
pub mod report;
pub mod sim;
pub mod sos;
pub mod synth;
pub mod synth_linalg;
pub mod verify;

pub use builder::{Builder, Synthesis};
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

/// Where a verified certificate came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Provenance {
    /// A certificate file whose spec hash matched; only verification ran.
    Reused,
    /// Synthesized now.
    Synthesized,
}

/// The verified certificate for a spec: the one in `cert_path` when its
/// spec hash matches (only the pure-Rust verification runs), otherwise a
/// fresh synthesis. A matching certificate that fails verification is an
/// error, never silently replaced: it was edited or corrupted.
pub fn certify(
    problem: &Problem,
    cert_path: Option<&std::path::Path>,
    opts: &synth::Options,
) -> Result<
    (
        certificate::Verified<certificate::Certificate>,
        Provenance,
        Vec<synth::SetReport>,
    ),
    String,
> {
    if let Some(path) = cert_path.filter(|p| p.exists()) {
        let cert = certificate::read(path)?;
        if cert.spec_sha256 == problem.spec_sha256 {
            return verify::verify(problem, cert)
                .map(|v| (v, Provenance::Reused, Vec::new()))
                .map_err(|fs| {
                    let list: Vec<String> = fs.iter().map(|f| format!("  {f}")).collect();
                    format!(
                        "the certificate `{}` fails verification; it was edited or corrupted:\n{}",
                        path.display(),
                        list.join("\n")
                    )
                });
        }
        if !cfg!(feature = "solver") {
            return Err(format!(
                "the certificate `{}` is for another version of the spec, and this build cannot re-synthesize \
                 (the `solver` feature is off); regenerate it with `mpcbf-gen synth --write`",
                path.display()
            ));
        }
    }
    synth::synthesize(problem, opts)
        .map(|(v, r)| (v, Provenance::Synthesized, r))
        .map_err(|e| e.to_string())
}

/// Loads a spec and its verified certificate (reused from beside the spec
/// when it matches, else synthesized), then emits the controller module.
pub fn generate(
    spec: &std::path::Path,
    label: &str,
    opts: &synth::Options,
) -> Result<(Problem, String), String> {
    let problem = load(spec).map_err(|e| e.to_string())?;
    let (cert, _, _) = certify(&problem, Some(&certificate::path_for(spec)), opts)?;
    let src = emit::module(&problem, &cert, label);
    Ok((problem, src))
}

//! Pass `certify`, and `load` before it: a spec read and validated
//! (`mpcbf-dsl`), checked by [`precheck()`], and given a verified
//! certificate, reused from its file or synthesized.
//!
//! Assumes: a `Problem` that passed [`precheck()`]. Guarantees: a
//! `Verified<Certificate>`, which only [`verify`] builds: every condition
//! recomputed from the stored `P`, `K` (and SOS multipliers, rounding
//! included) on the exact discretized model, the solver never trusted;
//! or a typed error naming every fixed point without a set.
//!
//! The folder holds the pass and what it proves with:
//! - [`synth`]: the SOS/LMI programs (on Clarabel with the `solver`
//!   feature); [`verify`]: the gate; [`certificate`]: the format and the
//!   `Verified` marker; [`mod@precheck`] and [`dt_rate`]: checks before any
//!   program;
//! - [`tube`]: the disturbance tube (linear and nonlinear error boxes);
//!   [`sampling_gap`]: the proven gap to the sampled continuous plant;
//!   [`robust_poly`]: a polynomial set's robust conditions; [`contraction`]:
//!   each set's contraction claim;
//! - the algebra they share: [`interval`] (outward-rounded intervals and
//!   boxes), [`rigor`] and [`sos`] (proofs with their rounding),
//!   [`quadratic`] (constraints as quadratic forms, the S-lemma),
//!   [`polynomial_loop`] (polynomial dynamics around a fixed point under a
//!   law) and [`linalg`] (eigenvalues that never panic, LQR).

pub mod certificate;
pub mod contraction;
pub mod dt_rate;
pub mod interval;
pub mod linalg;
pub mod polynomial_loop;
pub mod precheck;
pub mod quadratic;
pub mod rigor;
pub mod robust_poly;
pub mod sampling_gap;
pub mod sos;
pub mod synth;
pub mod tube;
pub mod verify;

use std::path::{Path, PathBuf};

use mpcbf_dsl::{Diagnostics, Problem};

use certificate::{Certificate, Verified};
pub use precheck::precheck;

/// Reads and validates a spec file, and runs the checks that need the
/// tube but no solver (`precheck()`). The file name in diagnostics
/// is the path as given, so messages point where the user looked.
///
/// At most one byte more than [`mpcbf_dsl::MAX_SPEC_BYTES`] is read, so a
/// device or a huge file is refused without reading it to the end.
pub fn load(path: &Path) -> Result<Problem, LoadError> {
    use std::io::Read;
    let io = |e| LoadError::Io(path.to_path_buf(), e);
    let file = std::fs::File::open(path).map_err(io)?;
    if file.metadata().map_err(io)?.is_dir() {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "it is a directory",
        )));
    }
    let mut bytes = Vec::new();
    file.take(mpcbf_dsl::MAX_SPEC_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    load_bytes(&bytes, &path.display().to_string())
}

/// [`load`] for a spec held in memory (the Python package's `loads`):
/// validates `bytes` and runs `precheck()`; `name` stands for the
/// file in diagnostics.
pub fn load_bytes(bytes: &[u8], name: &str) -> Result<Problem, LoadError> {
    let problem = mpcbf_dsl::compile_bytes(bytes, name).map_err(LoadError::Spec)?;
    if let Err(d) = precheck(&problem) {
        return Err(LoadError::Precheck(Box::new(problem), d));
    }
    Ok(problem)
}

/// Why a spec could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The file could not be read.
    #[error("error: cannot read `{path}`: {err}", path = .0.display(), err = .1)]
    Io(PathBuf, std::io::Error),
    /// The spec has errors.
    #[error("{0}")]
    Spec(Diagnostics),
    /// The spec is valid, and a check that needs the tube failed
    /// (`precheck()`): the validated problem comes with the errors,
    /// so that a front door can show the numbers they depend on.
    #[error("{1}")]
    Precheck(Box<Problem>, Diagnostics),
}

impl LoadError {
    /// The diagnostics of a spec that has errors; `None` for a file that
    /// cannot be read.
    pub fn diagnostics(&self) -> Option<&Diagnostics> {
        match self {
            LoadError::Spec(d) | LoadError::Precheck(_, d) => Some(d),
            LoadError::Io(..) => None,
        }
    }
}

/// Where a verified certificate came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Provenance {
    /// A certificate file whose spec hash matched; only verification ran.
    Reused {
        /// The file's `format_version`; older than
        /// [`certificate::CERTIFICATE_FORMAT`] means it was read in an old
        /// layout and `mpcbf-gen synth --write` would rewrite it.
        format: u32,
    },
    /// Synthesized now.
    Synthesized {
        /// Whether a certificate file existed but was made for another
        /// version of the spec (it was not changed: `synth --write` writes
        /// the new one). Front doors say so rather than re-synthesize
        /// silently.
        replaced_stale: bool,
    },
}

/// Why no verified certificate could be had for a spec.
#[derive(Debug, thiserror::Error)]
pub enum CertifyError {
    /// The certificate file exists but cannot be read.
    #[error(transparent)]
    Read(#[from] certificate::ReadError),
    /// The certificate matches the spec but fails verification.
    #[error(
        "the certificate `{}` fails verification; it was edited or corrupted:\n{}",
        path.display(),
        verify::list(failures).trim_end()
    )]
    Tampered {
        /// The file.
        path: PathBuf,
        /// What failed.
        failures: Vec<verify::Failure>,
    },
    /// No certificate for this version of the spec, and none may be made
    /// here: the one error for "needs synthesis", whether the file is
    /// missing or stale, and whether the caller never synthesizes
    /// ([`reuse`], [`crate::load_committed`], a `Builder` with
    /// `Synthesis::Never`) or the build has no solver.
    #[error(
        "the certificate `{}` {found}, and {why}; run `mpcbf-gen synth {} --write` and commit it",
        path.display(),
        spec_of(path)
    )]
    NeedsSynthesis {
        /// The file.
        path: PathBuf,
        /// Missing, or made for another version of the spec.
        found: Found,
        /// Why no certificate is synthesized here.
        why: NoSynthesis,
    },
    /// Synthesis failed for one or more fixed points.
    #[error("{error}")]
    Synth {
        /// Every failure.
        error: synth::SynthError,
        /// The failures located in the spec, as `check` reports errors
        /// (`None` for a problem without a source map).
        diagnostics: Option<Diagnostics>,
    },
}

/// What was found where a spec's certificate belongs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Found {
    /// No file.
    Missing,
    /// A certificate whose spec hash is another version's.
    OtherVersion,
}

impl std::fmt::Display for Found {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Found::Missing => "is missing",
            Found::OtherVersion => "was made for another version of the spec",
        })
    }
}

/// Why a certificate that is needed is not synthesized.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoSynthesis {
    /// The caller only reuses committed certificates.
    NotAllowed,
    /// This build has no solver (the `solver` feature is off).
    NoSolver,
}

impl std::fmt::Display for NoSynthesis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            NoSynthesis::NotAllowed => "this call only reuses committed certificates",
            NoSynthesis::NoSolver => "this build cannot synthesize (the `solver` feature is off)",
        })
    }
}

/// The spec a certificate path belongs to (`x.cert.json` → `x.mpcbf`), for
/// the command that makes it.
fn spec_of(path: &Path) -> String {
    let s = path.display().to_string();
    match s.strip_suffix(".cert.json") {
        Some(stem) => format!("{stem}.mpcbf"),
        None => "SPEC".to_string(),
    }
}

impl CertifyError {
    /// The failure as located diagnostics, when it has them (synthesis
    /// failures of a problem loaded from a spec).
    pub fn diagnostics(&self) -> Option<&Diagnostics> {
        match self {
            CertifyError::Synth { diagnostics, .. } => diagnostics.as_ref(),
            _ => None,
        }
    }
}

/// A verified certificate, where it came from, and what synthesis measured
/// (empty when it was reused).
pub type Certified = (Verified<Certificate>, Provenance, Vec<synth::SetReport>);

/// The verified certificate for a spec: the one in `cert_path` when its
/// spec hash matches (only the pure-Rust verification runs), otherwise a
/// fresh synthesis. A matching certificate that fails verification is an
/// error, never silently replaced: it was edited or corrupted.
pub fn certify(
    problem: &Problem,
    cert_path: Option<&Path>,
    opts: &synth::Options,
) -> Result<Certified, CertifyError> {
    let mut replaced_stale = false;
    if let Some(path) = cert_path.filter(|p| p.exists()) {
        let cert = certificate::read(path)?;
        if cert.spec_sha256 == problem.spec_sha256 {
            let format = cert.format_version;
            return verify::verify(problem, cert)
                .map(|v| (v, Provenance::Reused { format }, Vec::new()))
                .map_err(|failures| CertifyError::Tampered {
                    path: path.to_path_buf(),
                    failures,
                });
        }
        if !cfg!(feature = "solver") {
            return Err(CertifyError::NeedsSynthesis {
                path: path.to_path_buf(),
                found: Found::OtherVersion,
                why: NoSynthesis::NoSolver,
            });
        }
        replaced_stale = true;
    }
    let (v, r) = synth::synthesize(problem, opts).map_err(|error| CertifyError::Synth {
        diagnostics: error.diagnostics(problem),
        error,
    })?;
    Ok((v, Provenance::Synthesized { replaced_stale }, r))
}

/// The certificate at `path`, verified, when it was made for this version
/// of the spec; never synthesizes. The one reuse path of every caller that
/// must not run the solver.
pub fn reuse(problem: &Problem, path: &Path) -> Result<Verified<Certificate>, CertifyError> {
    let needs = |found| CertifyError::NeedsSynthesis {
        path: path.to_path_buf(),
        found,
        why: NoSynthesis::NotAllowed,
    };
    if !path.exists() {
        return Err(needs(Found::Missing));
    }
    let cert = certificate::read(path)?;
    if cert.spec_sha256 != problem.spec_sha256 {
        return Err(needs(Found::OtherVersion));
    }
    verify::verify(problem, cert).map_err(|failures| CertifyError::Tampered {
        path: path.to_path_buf(),
        failures,
    })
}

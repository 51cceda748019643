//! The build.rs front door, shaped like prost-build and LALRPOP: a builder
//! with `&mut self` setters and a `compile` call.
//!
//! In `build.rs`:
//!
//! ```no_run
//! mpcbf_codegen::Builder::new()
//!     .spec("specs/linear2d.mpcbf")
//!     .compile()
//!     .unwrap_or_else(|e| e.exit());
//! ```
//!
//! and in `src/lib.rs`:
//! `pub mod linear2d { mpcbf_runtime::include_controller!("linear2d"); }`.

use std::path::{Path, PathBuf};

use crate::certify::synth::Options;

/// Whether a build may run the SDP solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Synthesis {
    /// Use the certificate beside the spec when it matches; synthesize
    /// otherwise (needs the `solver` feature and a system BLAS/LAPACK).
    #[default]
    IfNeeded,
    /// Only ever verify the committed certificate; a missing or stale one
    /// fails the build with instructions.
    Never,
}

/// Generates controller modules into `OUT_DIR` (or another directory).
#[derive(Debug, Clone, Default)]
pub struct Builder {
    specs: Vec<PathBuf>,
    out_dir: Option<PathBuf>,
    synthesis: Synthesis,
    cargo: bool,
    emit: crate::emit::Options,
}

/// Why a build failed; [`BuildError::exit`] prints it for Cargo and exits.
#[derive(Debug, thiserror::Error)]
#[error("mpcbf: {}: {failure}", spec.display())]
pub struct BuildError {
    /// The spec that failed (empty when no spec was reached).
    pub spec: PathBuf,
    /// What failed.
    pub failure: BuildFailure,
}

/// What failed in a build.
#[derive(Debug, thiserror::Error)]
pub enum BuildFailure {
    /// Neither `OUT_DIR` nor [`Builder::out_dir`] says where to write.
    #[error("OUT_DIR is not set: call compile() from build.rs or set out_dir()")]
    NoOutDir,
    /// The spec could not be loaded.
    #[error(transparent)]
    Load(#[from] crate::LoadError),
    /// No verified certificate.
    #[error(transparent)]
    Certify(#[from] crate::CertifyError),
    /// The module could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

impl BuildError {
    /// Prints the error as `cargo:warning=` lines (which Cargo shows even
    /// for a failing build script) and on stderr, then exits with status 1:
    /// the build fails with a readable message and no panic backtrace.
    pub fn exit(&self) -> ! {
        // Synthesis failures are told located, as `check` tells errors.
        let text = match &self.failure {
            BuildFailure::Certify(e) => e.diagnostics().map(|d| d.render_plain()),
            _ => None,
        }
        .unwrap_or_else(|| self.to_string());
        for line in text.lines() {
            println!("cargo:warning={line}");
        }
        eprintln!("{text}");
        std::process::exit(1)
    }
}

impl Builder {
    /// A builder that writes to `OUT_DIR` and prints Cargo directives.
    pub fn new() -> Self {
        Builder {
            cargo: true,
            ..Default::default()
        }
    }

    /// Adds a spec; its module is named after the spec's file stem.
    pub fn spec(&mut self, path: impl AsRef<Path>) -> &mut Self {
        self.specs.push(path.as_ref().to_path_buf());
        self
    }

    /// Writes somewhere other than `OUT_DIR`.
    pub fn out_dir(&mut self, dir: impl AsRef<Path>) -> &mut Self {
        self.out_dir = Some(dir.as_ref().to_path_buf());
        self
    }

    /// Whether synthesis may run (default [`Synthesis::IfNeeded`]).
    pub fn synthesis(&mut self, s: Synthesis) -> &mut Self {
        self.synthesis = s;
        self
    }

    /// Whether to emit the C API (default off): each module gets a `c_api`
    /// module of `extern "C"` functions, and its header is written to
    /// `include/<system>_controller.h` in the output directory. The crate
    /// that includes the module provides the panic handler and the
    /// `staticlib` crate type itself (docs/codegen.md, "C API").
    pub fn c_api(&mut self, on: bool) -> &mut Self {
        self.emit.c_api = on;
        self
    }

    /// Whether to print `cargo:` directives (default on; off for tests).
    pub fn cargo_directives(&mut self, on: bool) -> &mut Self {
        self.cargo = on;
        self
    }

    /// Generates every spec's module, writing each file only when its bytes
    /// changed (so unchanged specs do not trigger rebuilds), atomically.
    pub fn compile(&self) -> Result<Vec<PathBuf>, BuildError> {
        let out = match &self.out_dir {
            Some(d) => d.clone(),
            None => PathBuf::from(std::env::var_os("OUT_DIR").ok_or(BuildError {
                spec: PathBuf::new(),
                failure: BuildFailure::NoOutDir,
            })?),
        };
        let mut written = Vec::new();
        for spec in &self.specs {
            let path = self.compile_one(spec, &out).map_err(|failure| BuildError {
                spec: spec.clone(),
                failure,
            })?;
            written.push(path);
        }
        Ok(written)
    }

    fn compile_one(&self, spec: &Path, out: &Path) -> Result<PathBuf, BuildFailure> {
        let cert = crate::certify::certificate::path_for(spec);
        if self.cargo {
            // Emitting any rerun directive replaces Cargo's default rule,
            // so every file read is listed.
            println!("cargo:rerun-if-changed={}", spec.display());
            println!("cargo:rerun-if-changed={}", cert.display());
        }
        let problem = crate::load(spec)?;
        // The certificate is read once: reused as it is with
        // `Synthesis::Never` (a missing or stale one is
        // `CertifyError::NeedsSynthesis`), else reused or re-made.
        let compiled = if self.synthesis == Synthesis::Never {
            let certificate = crate::certify::reuse(&problem, &cert)?;
            let format = certificate.get().format_version;
            crate::Compiled::new(
                problem,
                certificate,
                crate::Provenance::Reused { format },
                Vec::new(),
            )
        } else {
            crate::compile(problem, Some(&cert), &Options::default())?
        };
        if self.cargo
            && compiled.provenance
                == (crate::Provenance::Synthesized {
                    replaced_stale: true,
                })
        {
            // Cargo shows warnings of a build script that succeeds too.
            println!(
                "cargo:warning=mpcbf: {} was made for another version of {}; synthesized a new one \
                 for this build (`mpcbf-gen synth {} --write` stores it)",
                cert.display(),
                spec.display(),
                spec.display()
            );
        }
        let label = spec
            .file_name()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        if self.cargo {
            let dropped = compiled.certificate.get().dropped.len();
            if dropped > 0 {
                println!(
                    "cargo:warning=mpcbf: {}: {dropped} auto fixed point(s) have no certified set and were left out (`mpcbf-gen synth {}` lists why)",
                    spec.display(),
                    spec.display()
                );
            }
            for line in compiled.warnings() {
                println!("cargo:warning=mpcbf: {}: {line}", spec.display());
            }
        }
        let src = compiled.module_with(&label, &self.emit);
        if self.emit.c_api {
            let header = out.join(crate::emit::c_header::path(&compiled.lowered));
            let text = crate::emit::c_header::header(&compiled.lowered, &label);
            crate::files::write_if_changed(&header, &text).map_err(|source| {
                BuildFailure::Write {
                    path: header.clone(),
                    source,
                }
            })?;
        }
        let stem = spec
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_else(|| compiled.problem.name.clone());
        let path = out.join(format!("{stem}.rs"));
        crate::files::write_if_changed(&path, &src).map_err(|source| BuildFailure::Write {
            path: path.clone(),
            source,
        })?;
        Ok(path)
    }
}

//! The compile chain after loading, written once: `certify → lower →
//! route`. Every front door (the build.rs [`crate::Builder`], [`crate::generate`],
//! the CLI, the lab's runs, reports and plots) takes a [`Compiled`], so each
//! pass runs once per command, the `route` pass's closed-loop probes
//! included.

use std::path::Path;

use mpcbf_dsl::Problem;

use crate::certify::certificate::{Certificate, Verified};
use crate::interp::Interpreted;
use crate::lower::Lowered;
use crate::route::graph::Graph;

use crate::certify::certificate;
use crate::certify::{CertifyError, LoadError, Provenance, load, synth};

/// A spec compiled as far as emission: what `emit` writes and what the lab
/// runs, each derived once.
#[derive(Debug, Clone)]
pub struct Compiled {
    /// The validated problem.
    pub problem: Problem,
    /// Its verified certificate.
    pub certificate: Verified<Certificate>,
    /// Where the certificate came from.
    pub provenance: Provenance,
    /// What synthesis measured per set (empty when the certificate was
    /// reused).
    pub reports: Vec<synth::SetReport>,
    /// The runtime's data (`crate::lower`).
    pub lowered: Lowered,
    /// The island graph and its routes (`crate::route`).
    pub graph: Graph,
}

impl Compiled {
    /// Runs `lower` and `route` on a problem and its verified certificate.
    pub fn new(
        problem: Problem,
        certificate: Verified<Certificate>,
        provenance: Provenance,
        reports: Vec<synth::SetReport>,
    ) -> Compiled {
        let lowered = crate::lower::lower(&problem, &certificate);
        let others = lowered.goals.get(1..).unwrap_or(&[]);
        let graph = crate::route::build(&lowered, problem.mpc.goal_fixed_point.as_deref(), others);
        Compiled {
            problem,
            certificate,
            provenance,
            reports,
            lowered,
            graph,
        }
    }

    /// The interpreted model of the controller `emit` writes: the same
    /// lowered data and island graph.
    pub fn model(&self) -> Interpreted {
        Interpreted::new(self.lowered.clone(), Some(self.graph.clone()))
    }

    /// The controller module's formatted source (`crate::emit::module`).
    pub fn module(&self, spec_label: &str) -> String {
        crate::emit::module(&self.lowered, &self.graph, spec_label)
    }

    /// [`Compiled::module`] with [`crate::emit::Options`] (the C API).
    pub fn module_with(&self, spec_label: &str, opts: &crate::emit::Options) -> String {
        crate::emit::module_with(&self.lowered, &self.graph, spec_label, opts)
    }

    /// What a build should say about the graph ([`Graph::warnings`]).
    pub fn warnings(&self) -> Vec<String> {
        self.graph.warnings(&self.lowered)
    }
}

/// `certify → lower → route` for a loaded problem: the certificate at
/// `cert_path` when its spec hash matches (only verification runs),
/// otherwise a fresh synthesis (see [`crate::certify()`]).
pub fn compile(
    problem: Problem,
    cert_path: Option<&Path>,
    opts: &synth::Options,
) -> Result<Compiled, CertifyError> {
    let (certificate, provenance, reports) = crate::certify(&problem, cert_path, opts)?;
    Ok(Compiled::new(problem, certificate, provenance, reports))
}

/// A spec and the committed certificate beside it, compiled; never
/// synthesizes ([`crate::load_committed`]). For tests, tools and builds
/// that must not run the solver.
pub fn compile_committed(spec: &Path) -> Result<Compiled, GenerateError> {
    let (problem, certificate) = crate::load_committed(spec)?;
    let format = certificate.get().format_version;
    Ok(Compiled::new(
        problem,
        certificate,
        Provenance::Reused { format },
        Vec::new(),
    ))
}

/// A spec and the committed certificate beside it, verified; never
/// synthesizes. For tests, tools and builds that must not run the solver.
pub fn load_committed(spec: &Path) -> Result<(Problem, Verified<Certificate>), GenerateError> {
    let problem = load(spec)?;
    let verified = crate::certify::reuse(&problem, &certificate::path_for(spec))?;
    Ok((problem, verified))
}

/// Why [`generate`] failed.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    /// The spec could not be loaded.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// No verified certificate.
    #[error(transparent)]
    Certify(#[from] CertifyError),
}

/// Loads a spec, compiles it with its certificate (reused from beside the
/// spec when it matches, else synthesized) and emits the controller module:
/// the whole chain, `load → certify → lower → route → emit`.
pub fn generate(
    spec: &Path,
    label: &str,
    opts: &synth::Options,
) -> Result<(Compiled, String), GenerateError> {
    let problem = load(spec)?;
    let compiled = compile(problem, Some(&certificate::path_for(spec)), opts)?;
    let src = compiled.module(label);
    Ok((compiled, src))
}

//! # mpcbf-codegen
//!
//! The build-time compiler, and only that: the library a firmware crate's
//! `build.rs` uses carries no command line, plotting or simulation (those
//! are `mpcbf-cli` and `mpcbf-sim`, which sit beside it as bindgen-cli sits
//! beside bindgen). The passes, each with a typed input and output, one
//! module each:
//!
//! ```text
//! load (mpcbf-dsl) → certify (synth → verify) → lower → route → emit
//!   Problem           Verified<Certificate>     Lowered  Graph   source
//! ```
//!
//! - `certify`: `load`, `precheck` and the certificate: synthesis on
//!   Clarabel (feature `solver`), the pure-Rust gate every certificate
//!   must pass, and the tubes, gaps and proofs they share;
//! - `lower`: a problem and its verified certificate as the runtime's
//!   data, which both `emit` and the interpreted model (`interp`) read;
//! - `route`: the island graph, decided by the runtime's controller on
//!   the lowered model, and the arrival bounds;
//! - `emit`: tokens, formatted once, for a module or a standalone crate.
//!
//! [`compile`] chains `certify → lower → route` into one [`Compiled`],
//! which every front door takes ([`generate`], the build.rs [`Builder`],
//! the CLI, the lab); docs/architecture.md says what each pass assumes and
//! guarantees. This file only declares and re-exports: no pass lives here.
//!
//! **The front door is the whole API.** The passes are the crate's own
//! modules; what is public is the pipeline ([`load`], [`compile`],
//! [`Builder`], [`generate`]), its options ([`SynthOptions`],
//! [`EmitOptions`]), its errors, what a [`Compiled`] holds (the
//! [`Certificate`], the [`Tube`], the [`Graph`], the [`Lowered`] model)
//! and the files it reads and writes ([`certificate_path`],
//! [`write_crate`], …). The CLI, the lab and the Python package use
//! nothing else (`tests/tests/front_door.rs`). The feature `internals`
//! makes the passes public for the workspace's own tests and benches,
//! which check each on its own; it is not an API.
#![deny(missing_docs)]
// Numerical checks are written `!(margin > MIN)` on purpose: a NaN margin
// must fail the check, and the negated form makes that explicit.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

// The passes and their helpers are the crate's own. With the feature
// `internals` (the workspace's tests and benches, which check each pass on
// its own) they are public modules; nothing else turns it on, and the
// front door below is the whole API without it.
macro_rules! passes {
    ($($(#[$doc:meta])* $name:ident;)*) => {$(
        $(#[$doc])*
        #[cfg(feature = "internals")]
        pub mod $name;
        #[cfg(not(feature = "internals"))]
        mod $name;
    )*};
}

passes! {
    /// The build.rs front door.
    builder;
    /// Load and certify: synthesis, verification, the certificate.
    certify;
    /// Numbers as generated code and summaries print them.
    display;
    /// Tokens for a module or a standalone crate.
    emit;
    /// Atomic writes of generated files.
    files;
    /// The lowered model behind the runtime's `Model` trait.
    interp;
    /// A problem and its certificate as the runtime's data.
    lower;
    /// The island graph and the arrival bounds.
    route;
}
mod compile;

// The pipeline: its front doors, passes chained, and their errors.
pub use builder::{BuildError, BuildFailure, Builder, Synthesis};
pub use certify::{
    Certified, CertifyError, Found, LoadError, NoSynthesis, Provenance, certify, load, load_bytes,
    reuse,
};
pub use compile::{Compiled, GenerateError, compile, compile_committed, generate, load_committed};
pub use mpcbf_dsl::{Diagnostics, Problem};

// The passes' options.
pub use certify::certificate::Invariance;
pub use certify::synth::{NoticeHook, Options as SynthOptions, ProgressHook};
pub use emit::Options as EmitOptions;
pub use emit::krate::Runtime;

// What a compile holds, which the CLI's and the lab's reports read.
pub use certify::certificate::{Certificate, CertifiedSet, SetFacts, Verified};
pub use certify::sampling_gap::{NoGap, SamplingGap};
pub use certify::synth::SetReport;
pub use certify::tube::{Tube, TubeError};
pub use interp::Interpreted;
pub use lower::Lowered;
pub use route::graph::{EdgeKind, Graph};

// The files the pipeline reads and writes, and the facts a report derives
// from a problem before it is certified (`check`'s summary, `budget`).
pub use certify::certificate::{
    CERTIFICATE_FORMAT, path_for as certificate_path, read as read_certificate,
    to_json as certificate_json, write as write_certificate,
};
pub use certify::sampling_gap::{default_cuts, gap as sampling_gap};
pub use certify::synth::contraction_claims::attach_listed as add_contraction_claims;
pub use emit::krate::{files as crate_files, foreign as foreign_files, write as write_crate};
pub use lower::{dims as runtime_dims, nonzeros};

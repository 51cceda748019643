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
//! - [`mod@certify`]: `load`, `precheck` and the certificate: synthesis on
//!   Clarabel (feature `solver`), the pure-Rust gate every certificate
//!   must pass, and the tubes, gaps and proofs they share;
//! - [`lower`]: a problem and its verified certificate as the runtime's
//!   data, which both `emit` and the interpreted model ([`interp`]) read;
//! - [`route`]: the island graph, decided by the runtime's controller on
//!   the lowered model, and the arrival bounds;
//! - [`emit`]: tokens, formatted once, for a module or a standalone crate.
//!
//! [`compile`] chains `certify → lower → route` into one [`Compiled`],
//! which every front door takes ([`generate`], the build.rs [`Builder`],
//! the CLI, the lab); docs/architecture.md says what each pass assumes and
//! guarantees. This file only declares and re-exports: no pass lives here.
#![deny(missing_docs)]
// Numerical checks are written `!(margin > MIN)` on purpose: a NaN margin
// must fail the check, and the negated form makes that explicit.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod builder;
pub mod certify;
mod compile;
pub mod display;
pub mod emit;
pub mod files;
pub mod interp;
pub mod lower;
pub mod route;

pub use builder::{BuildError, BuildFailure, Builder, Synthesis};
pub use certify::{
    Certified, CertifyError, Found, LoadError, NoSynthesis, Provenance, certify, load, load_bytes,
};
pub use compile::{Compiled, GenerateError, compile, compile_committed, generate, load_committed};
pub use mpcbf_dsl::{Diagnostics, Problem};

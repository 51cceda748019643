//! # mpcbf-runtime
//!
//! What runs on the target: the [`Model`] trait that generated controllers
//! implement, a structured interior-point solver ([`ipm`]), plan
//! verification on the exact model, and the Theorem 1 fallback
//! ([`Controller`]). This crate is `#![no_std]`, never allocates (all
//! storage comes from the caller, see [`workspace_len`]), and never depends
//! on the build-time SDP solver. docs/runtime.md explains the design.
#![no_std]
#![deny(missing_docs)]
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod controller;
pub mod dense;
pub mod ipm;
pub mod model;

pub use controller::{
    BuildError, Controller, Plan, Settings, Status, Subproblem, n_constraints, workspace_len,
};
pub use model::{Cost, Dims, Model, SafeKind, TerminalSet};

/// The runtime's version, for generated headers and compatibility checks.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

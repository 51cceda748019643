//! # mpcbf-runtime
//!
//! What runs on the target: the `Model` trait that generated controllers
//! implement, the structured online solver, plan verification and the
//! Theorem 1 fallback. This crate is `#![no_std]`, never allocates, and never
//! depends on the build-time SDP solver.
//!
//! It is a skeleton for now; the online solver arrives with its own issue.
#![no_std]
#![deny(missing_docs)]

/// The runtime's version, for generated headers and compatibility checks.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

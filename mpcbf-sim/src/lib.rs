//! # mpcbf-sim
//!
//! The lab: everything that runs controllers on a computer rather than
//! compiling them. Firmware never depends on it; `mpcbf-codegen`, which
//! build scripts use, does not either.
//!
//! Every entry point takes an [`mpcbf_codegen::Compiled`] spec, so a command
//! compiles (and probes the island graph) once.
//!
//! - [`interp`]: the runtime's `Model` over a spec's lowered data (it
//!   lives in `mpcbf-codegen`, whose `route` pass probes it);
//! - [`closed_loop`]: closed loops with the baselines of the paper (classic
//!   MPC, long-horizon MPC, CBF-only);
//! - [`plant`]: the plant a loop runs on (the exact model or the
//!   continuous-time field) and the disturbances drawn per step;
//! - [`compare`]: every controller on every scenario, as one table;
//! - [`region`]: the sampling box, grids and random safe starts;
//! - [`roa`] and [`montecarlo`]: the region-of-attraction map and random
//!   safe starts, with their tallies;
//! - [`parallel`]: independent runs on every core, in a deterministic order;
//! - [`plot`]: the SVG figures;
//! - [`report`]: the summaries `check` and `synth` print;
//! - [`trajectory`]: a run's per-step arrays (`simulate --trajectory`, the
//!   Python package);
//! - [`clarabel_oracle`]: the online subproblem rebuilt for Clarabel (feature
//!   `solver`), for tests and benchmarks.
#![deny(missing_docs)]
#![allow(clippy::neg_cmp_op_on_partial_ord)]

#[cfg(feature = "solver")]
pub mod clarabel_oracle;
pub mod closed_loop;
pub mod compare;
pub mod montecarlo;
pub mod parallel;
pub mod plant;
pub mod plot;
pub mod region;
pub mod report;
pub mod roa;
pub mod steering;
pub mod trajectory;

pub use closed_loop::{Draw, Kind, Options, Plant, RunReport, Start, Trace, run, scenarios};
pub use mpcbf_codegen::Compiled;
pub use mpcbf_codegen::Interpreted;
pub use trajectory::Trajectory;

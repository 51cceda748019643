//! Per-step times of every spec's generated controller along its first
//! scenario's closed loop: the median, the 99th percentile and the slowest
//! step, beside the subproblems and iterations each step took and the
//! worst case `mpcbf-gen budget` allows (docs/runtime.md, "Tails").
//!
//! ```text
//! cargo run --release -p mpcbf-tests --example step_times [REPLAYS]
//! ```
//!
//! Each step's time is its median over `REPLAYS` (default 5) replays of
//! the loop from a reset controller, so the tail is the controller's and
//! not the machine's; the largest single measurement is printed too.

use mpcbf_runtime::{Model, Settings, budget_sparse};
use mpcbf_tests::{generated, timing};

fn row<M: Model + Clone>(name: &str, m: M, replays: usize) {
    let path = mpcbf_tests::root().join(format!("specs/{name}.mpcbf"));
    let p = mpcbf_codegen::load(&path).expect("the spec loads");
    let s = &p.scenarios[0];
    let d = m.dims();
    let b = budget_sparse(d, &Settings::default(), mpcbf_codegen::lower::nonzeros(&p));
    let t = timing::closed_loop(m, &s.x0, s.steps, replays);
    let worst = t.iterations.iter().copied().max().unwrap_or(0);
    println!(
        "| {name} | {} | {:.1} µs | {:.1} µs | {:.1} µs | {:.2} | {:.1} µs | {:.2} | {:.1} | {worst} | {} |",
        t.steps,
        t.median() * 1e6,
        t.p99() * 1e6,
        t.max() * 1e6,
        t.max() / t.median(),
        t.raw_max * 1e6,
        t.subproblems_per_step(),
        t.iterations_per_subproblem(),
        b.max_iterations,
    );
}

fn main() {
    let replays = std::env::args()
        .nth(1)
        .and_then(|r| r.parse().ok())
        .unwrap_or(5);
    println!(
        "| spec | steps | median | p99 | max | max / median | largest single | subproblems / step | iterations / subproblem | most iterations in a step | budget |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    row("linear2d", generated::linear2d::Linear2d, replays);
    row(
        "double_integrator",
        generated::double_integrator::DoubleIntegrator,
        replays,
    );
    row(
        "superellipse",
        generated::superellipse::Superellipse,
        replays,
    );
    row("van_der_pol", generated::van_der_pol::VanDerPol, replays);
    row("rigid_body", generated::rigid_body::RigidBody, replays);
    row("quadrotor", generated::quadrotor::Quadrotor, replays);
}

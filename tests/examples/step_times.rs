//! Per-step times of every spec's generated controller along each of its
//! scenarios' closed loops: the median, the 99th percentile and the slowest
//! step, the first (cold) step aside and printed on its own, beside the
//! subproblems and iterations each step took and the worst case
//! `mpcbf-gen budget` allows (docs/runtime.md, "Tails").
//!
//! ```text
//! cargo run --release -p mpcbf-tests --example step_times [REPLAYS]
//! ```
//!
//! Each step's time is its median over `REPLAYS` (default 5) replays of
//! the loop from a reset controller, so the tail is the controller's and
//! not the machine's. `TOP=k` also lists each loop's `k` slowest warm
//! steps with their subproblems and iterations, to say what a tail is.

use mpcbf_runtime::{Model, Settings, budget_sparse};
use mpcbf_tests::{generated, timing};

fn rows<M: Model + Clone>(name: &str, m: M, replays: usize) {
    let path = mpcbf_tests::root().join(format!("specs/{name}.mpcbf"));
    let p = mpcbf_codegen::load(&path).expect("the spec loads");
    let d = m.dims();
    let b = budget_sparse(d, &Settings::default(), mpcbf_codegen::nonzeros(&p));
    for s in &p.scenarios {
        let t = timing::closed_loop(m.clone(), &s.x0, s.steps, replays);
        let w = t.warm();
        let worst = t.iterations.iter().copied().max().unwrap_or(0);
        println!(
            "| {name} | {} | {} | {:.1} µs | {:.1} µs | {:.1} µs | {:.1} µs | {:.2} | {:.2} | {:.2} | {:.1} | {worst} | {} |",
            s.name,
            t.steps,
            t.per_step[0] * 1e6,
            w.median() * 1e6,
            w.p99() * 1e6,
            w.max() * 1e6,
            w.p99() / w.median(),
            w.max() / w.median(),
            t.subproblems_per_step(),
            t.iterations_per_subproblem(),
            b.max_iterations,
        );
        if let Some(k) = std::env::var("TOP").ok().and_then(|v| v.parse().ok()) {
            let mut order: Vec<usize> = (1..t.steps).collect();
            order.sort_by(|&a, &b| t.per_step[b].total_cmp(&t.per_step[a]));
            for &i in order.iter().take(k) {
                eprintln!(
                    "    step {i}: {:.1} µs, {} subproblems, {} iterations",
                    t.per_step[i] * 1e6,
                    t.subproblems[i],
                    t.iterations[i]
                );
            }
        }
    }
}

fn main() {
    let replays = std::env::args()
        .nth(1)
        .and_then(|r| r.parse().ok())
        .unwrap_or(5);
    println!(
        "| spec | scenario | steps | first step | median | p99 | max | p99 / median | max / median | subproblems / step | iterations / subproblem | most iterations in a step | budget |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    rows("linear2d", generated::linear2d::Linear2d, replays);
    rows(
        "double_integrator",
        generated::double_integrator::DoubleIntegrator,
        replays,
    );
    rows(
        "superellipse",
        generated::superellipse::Superellipse,
        replays,
    );
    rows("van_der_pol", generated::van_der_pol::VanDerPol, replays);
    rows("rigid_body", generated::rigid_body::RigidBody, replays);
    rows("quadrotor", generated::quadrotor::Quadrotor, replays);
}

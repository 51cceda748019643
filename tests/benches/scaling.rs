//! The scaling benchmark (docs/runtime.md, "Scaling"): the generated
//! controllers of chains of `k` double integrators (`nx = 2k`, `nu = k`,
//! `k ∈ {1, 2, 4, 6, 8}`) with horizons `N ∈ {10, 20, 40}`, each replaying
//! its scenario's closed loop from a reset controller.
//!
//! ```text
//! cargo bench -p mpcbf-tests --features scaling --bench scaling
//! ```
//!
//! For every chain it prints the median, 99th-percentile and slowest step
//! (each step's time is its median over the replays), the subproblems per
//! step and the interior-point iterations per subproblem, then the fitted
//! log-log slopes in `N` and in `nx`, as a Markdown table. It writes the
//! table and a log-log plot into `SCALING_OUT` (relative to the workspace
//! root; default `target/scaling`).
//! `SCALING_REPLAYS` sets the replays per chain (default 5).
//!
//! All chains run in one process, one after the other, so their ratios are
//! measured side by side.

use std::fmt::Write as _;

use mpcbf_runtime::{Model, Settings, budget_sparse};
use mpcbf_sim::plot::{Curve, loglog};
use mpcbf_tests::{scaling, timing};

/// One chain's figures.
struct Row {
    k: usize,
    n: usize,
    times: timing::LoopTimes,
    flops_per_iteration: u64,
}

fn measure<M: Model + Clone>(k: usize, n: usize, m: M, replays: usize) -> Row {
    let path = mpcbf_tests::root().join(format!("tests/scaling/chain{k}_n{n}.mpcbf"));
    let p = mpcbf_codegen::load(&path).expect("the chain's spec loads");
    let s = &p.scenarios[0];
    // The chains' safe sets are boxes (one gradient nonzero per row) and
    // their A_d, B_d sparse; the solver skips those zeros, so the count
    // must too.
    let nz = mpcbf_codegen::lower::nonzeros(&p);
    let flops_per_iteration = budget_sparse(m.dims(), &Settings::default(), nz).flops_per_iteration;
    let times = timing::closed_loop(m, &s.x0, s.steps, replays);
    eprintln!(
        "chain{k}_n{n}: median {:.1} µs, {:.2} iterations per subproblem",
        times.median() * 1e6,
        times.iterations_per_subproblem()
    );
    Row {
        k,
        n,
        times,
        flops_per_iteration,
    }
}

/// The least-squares slope of `log y` against `log x`.
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = points.iter().map(|(x, y)| (x.ln(), y.ln())).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx) * (x - mx)).sum();
    sxy / sxx
}

fn main() {
    // `cargo bench` passes `--bench`; this harness takes no arguments.
    let replays = std::env::var("SCALING_REPLAYS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    macro_rules! rows {
        ($(($k:expr, $n:expr, $m:expr)),* $(,)?) => {
            vec![$(measure($k, $n, $m, replays)),*]
        };
    }
    let rows = rows!(
        (1, 10, scaling::chain1_n10::Chain1N10),
        (1, 20, scaling::chain1_n20::Chain1N20),
        (1, 40, scaling::chain1_n40::Chain1N40),
        (2, 10, scaling::chain2_n10::Chain2N10),
        (2, 20, scaling::chain2_n20::Chain2N20),
        (2, 40, scaling::chain2_n40::Chain2N40),
        (4, 10, scaling::chain4_n10::Chain4N10),
        (4, 20, scaling::chain4_n20::Chain4N20),
        (4, 40, scaling::chain4_n40::Chain4N40),
        (6, 10, scaling::chain6_n10::Chain6N10),
        (6, 20, scaling::chain6_n20::Chain6N20),
        (6, 40, scaling::chain6_n40::Chain6N40),
        (8, 10, scaling::chain8_n10::Chain8N10),
        (8, 20, scaling::chain8_n20::Chain8N20),
        (8, 40, scaling::chain8_n40::Chain8N40),
    );
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| k | nx | N | step median | p99 | max | subproblems / step | iterations / subproblem | flops / iteration | Gflop/s |"
    );
    let _ = writeln!(md, "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in &rows {
        let t = &r.times;
        let its_per_step = t.iterations.iter().sum::<usize>() as f64 / t.steps as f64;
        let rate = its_per_step * r.flops_per_iteration as f64 / t.median() / 1e9;
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.1} µs | {:.1} µs | {:.1} µs | {:.2} | {:.1} | {} | {:.2} |",
            r.k,
            2 * r.k,
            r.n,
            t.median() * 1e6,
            t.p99() * 1e6,
            t.max() * 1e6,
            t.subproblems_per_step(),
            t.iterations_per_subproblem(),
            r.flops_per_iteration,
            rate,
        );
    }
    let ks = [1, 2, 4, 6, 8];
    let ns = [10, 20, 40];
    let median = |k: usize, n: usize| {
        rows.iter()
            .find(|r| r.k == k && r.n == n)
            .map(|r| r.times.median())
            .unwrap_or(f64::NAN)
    };
    let _ = writeln!(md, "\nFitted log-log slopes of the step median:\n");
    for k in ks {
        let pts: Vec<(f64, f64)> = ns.iter().map(|&n| (n as f64, median(k, n))).collect();
        let _ = writeln!(md, "- in N at nx = {}: {:.2}", 2 * k, slope(&pts));
    }
    for n in ns {
        let pts: Vec<(f64, f64)> = ks.iter().map(|&k| (2.0 * k as f64, median(k, n))).collect();
        let local: Vec<String> = pts
            .windows(2)
            .map(|w| format!("{:.2}", (w[1].1 / w[0].1).ln() / (w[1].0 / w[0].0).ln()))
            .collect();
        let _ = writeln!(
            md,
            "- in nx at N = {n}: {:.2} (local, between consecutive nx: {})",
            slope(&pts),
            local.join(", ")
        );
    }
    println!("{md}");
    let curves: Vec<Curve> = ns
        .iter()
        .map(|&n| Curve {
            label: format!("N = {n}"),
            points: ks
                .iter()
                .map(|&k| (2.0 * k as f64, median(k, n) * 1e6))
                .collect(),
        })
        .collect();
    let svg = loglog(
        &curves,
        "states nx (chains of nx/2 double integrators)",
        "step median (µs)",
        "Generated controllers: step time against size",
    );
    // Relative to the workspace root: cargo runs benchmarks in the
    // package's directory, which is not where a user typed the command.
    let out = mpcbf_tests::root()
        .join(std::env::var("SCALING_OUT").unwrap_or_else(|_| "target/scaling".to_string()));
    std::fs::create_dir_all(&out).expect("the output directory can be created");
    std::fs::write(out.join("scaling.md"), &md).expect("the table can be written");
    std::fs::write(out.join("scaling.svg"), svg).expect("the plot can be written");
    eprintln!("wrote {}", out.join("scaling.svg").display());
}

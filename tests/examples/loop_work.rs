//! Every spec's scenarios as closed loops of the MPCBF controller (each
//! scenario in its own mode, controller or filter), with what a solver
//! change must keep and what it should lower, one line per run:
//!
//! ```text
//! cargo run --release -p mpcbf-tests --example loop_work [SPEC…]
//! ```
//!
//! - kept: the statuses (optimal / fallback / backup law / not certified),
//!   the violations, the step the goal was reached at, the closed-loop cost;
//! - lowered: the subproblems, the interior-point iterations and the most
//!   iterations any one step took;
//! - `inputs`: a hash of every applied input's bits, equal exactly when two
//!   builds apply the same inputs to the bit.
//!
//! The counts do not depend on the machine, so two builds are compared by
//! running this on each and diffing the outputs (docs/runtime.md). Loops
//! run on the interpreted model, which the tests hold equal to the
//! generated controllers.

use std::hash::{DefaultHasher, Hash, Hasher};

use mpcbf_sim::{Kind, Options};

fn main() {
    let only: Vec<String> = std::env::args().skip(1).collect();
    let opts = Options::default();
    let (mut total_sub, mut total_it) = (0usize, 0usize);
    println!(
        "spec scenario mode | optimal fallback backup uncertified | violations | goal | cost | subproblems iterations most | inputs"
    );
    for path in mpcbf_tests::specs() {
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        if !only.is_empty() && !only.contains(&name) {
            continue;
        }
        let compiled = mpcbf_codegen::compile_committed(&path).expect("the spec loads");
        for start in mpcbf_sim::scenarios(&compiled.problem) {
            let (report, trace) = mpcbf_sim::run(&compiled, Kind::Mpcbf, &start, &opts);
            let sub: usize = trace.work.iter().map(|w| w.subproblems).sum();
            let it: usize = trace.work.iter().map(|w| w.iterations).sum();
            let most = trace.work.iter().map(|w| w.iterations).max().unwrap_or(0);
            let mut h = DefaultHasher::new();
            for u in trace.inputs.iter().flatten() {
                u.to_bits().hash(&mut h);
            }
            let s = report.statuses;
            println!(
                "{name} {} {} | {} {} {} {} | {} | {} | {:.6} | {sub} {it} {most} | {:016x}",
                report.start,
                report.mode,
                s.optimal,
                s.fallback,
                s.backup_law,
                s.not_certified,
                report.violations,
                report
                    .goal_reached_at
                    .map_or_else(|| "-".to_string(), |k| k.to_string()),
                report.cost,
                h.finish()
            );
            total_sub += sub;
            total_it += it;
        }
    }
    println!("total | subproblems {total_sub} iterations {total_it}");
}

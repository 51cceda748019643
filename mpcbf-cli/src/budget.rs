//! `mpcbf-gen budget`: the worst-case work of one control step, so a
//! firmware engineer can budget the control period before flying
//! (docs/runtime.md, "Worst-case work").

use std::path::Path;
use std::process::ExitCode;

use mpcbf_codegen::{nonzeros, runtime_dims as dims};
use mpcbf_dsl::display::num;
use mpcbf_runtime::{REACH_ROUNDS, Settings, budget, budget_sparse};
use mpcbf_sim::report::{StepBudget, seconds};
use serde::Serialize;

/// What `budget --json` prints (documented in docs/runtime.md).
#[derive(Serialize)]
struct Report {
    spec: String,
    states: usize,
    inputs: usize,
    horizon: usize,
    sets: usize,
    safe_constraints: usize,
    safe_gradient_nonzeros: usize,
    a_nonzeros: usize,
    b_nonzeros: usize,
    solver_written: bool,
    max_subproblems: usize,
    max_iterations_per_subproblem: usize,
    max_iterations: usize,
    flops_per_iteration: u64,
    flops_per_iteration_generic: u64,
    flops_per_iteration_dense: u64,
    reach_test_flops: u64,
    /// The warm step's worst case (`mpcbf_runtime::warm_flops`; 0 for
    /// polynomial dynamics).
    warm_step_flops: u64,
    max_flops: u64,
    flops_per_second: f64,
    gflops: f64,
    max_step_seconds: f64,
    /// The spec's sample time (`null` without one).
    dt: Option<f64>,
    /// `max_step_seconds / dt` (`null` without a dt).
    period_fraction: Option<f64>,
    /// Whether the worst case fits the period (`null` without a dt).
    fits_period: Option<bool>,
    /// Per island but the goal's, the route follower's arrival bound in
    /// steps to the goal, within the spec's goal tolerance
    /// (docs/routing.md, "Arrival"); empty without a committed
    /// certificate.
    arrival: Vec<ArrivalBound>,
    /// The controller's workspace, bytes (`WORKSPACE_LEN` doubles).
    workspace_bytes: usize,
    /// Per goal the controller may be sent to (the spec's first), the
    /// bytes of its route and follower tables in generated code, and for
    /// the further goals their arrival bounds; empty without a committed
    /// certificate.
    goals: Vec<GoalStorage>,
}

/// One goal's tables and bounds.
#[derive(Serialize)]
struct GoalStorage {
    goal: String,
    table_bytes: usize,
    /// Its arrival bounds as `arrival` above (that list is goal 0's).
    arrival: Vec<ArrivalBound>,
}

/// One island's arrival bound.
#[derive(Serialize)]
struct ArrivalBound {
    island: String,
    /// `null`: none proven.
    steps: Option<usize>,
    /// Without a bound, why, and what would give one (as the text output
    /// says it); `null` with one.
    why: Option<String>,
}

/// The rate a step is timed at, from `--flops-per-second` or `--gflops`
/// (clap lets at most one through), else the default.
pub fn rate(flops_per_second: Option<f64>, gflops: Option<f64>) -> f64 {
    flops_per_second
        .or(gflops.map(|g| g * 1e9))
        .unwrap_or(mpcbf_sim::report::DEFAULT_FLOPS_PER_SECOND)
}

/// Prints the budget of `spec`'s controller at the default settings, with
/// the step time it implies at `rate` flop/s sustained, held against the
/// spec's dt.
pub fn run(spec: &Path, json: bool, rate: f64) -> Result<(), ExitCode> {
    let problem = mpcbf_codegen::load(spec).map_err(crate::fail)?;
    // The sets the controller has: the committed certificate's when it
    // matches the spec (automatic fixed points may have been dropped), else
    // one per fixed point, an upper bound.
    let sets = mpcbf_codegen::load_committed(spec)
        .map_or(problem.fixed_points.len(), |(_, cert)| {
            cert.get().sets.len()
        });
    let d = dims(&problem, sets);
    // The arrival bounds come from the island graph, so from a compile of
    // the committed certificate (no synthesis); without one there are none.
    let compiled = mpcbf_codegen::compile_committed(spec).ok();
    let bounds = |c: &mpcbf_codegen::Compiled, g: &mpcbf_codegen::Graph| -> Vec<ArrivalBound> {
        (0..g.next.len())
            .filter(|&j| j != g.goal)
            .map(|j| ArrivalBound {
                island: c.lowered.fixed_point(j).to_string(),
                steps: g.arrival.get(j).and_then(|a| a.reach),
                why: g
                    .arrival
                    .get(j)
                    .is_none_or(|a| a.reach.is_none())
                    .then(|| g.unbound_reason(&c.lowered, j)),
            })
            .collect()
    };
    let arrival = compiled
        .as_ref()
        .map_or_else(Vec::new, |c| bounds(c, &c.graph));
    let goals: Vec<GoalStorage> = compiled.as_ref().map_or_else(Vec::new, |c| {
        (0..c.graph.goal_count())
            .filter_map(|i| {
                let g = c.graph.goal_graph(i)?;
                Some(GoalStorage {
                    goal: c.lowered.fixed_point(g.goal).to_string(),
                    table_bytes: c.graph.goal_table_bytes(&c.lowered, i),
                    arrival: if i == 0 { Vec::new() } else { bounds(c, g) },
                })
            })
            .collect()
    });
    let settings = Settings::default();
    let nz = nonzeros(&problem);
    let b = budget_sparse(d, &settings, nz);
    let dense = budget(d, &settings);
    let generic = budget_sparse(
        d,
        &settings,
        mpcbf_runtime::Nonzeros {
            written: false,
            ..nz
        },
    );
    let period = StepBudget::of(&problem, sets, rate);
    debug_assert_eq!(period.max_flops, b.max_flops());
    let r = Report {
        spec: spec.display().to_string(),
        states: d.nx,
        inputs: d.nu,
        horizon: d.horizon,
        sets: d.n_sets,
        safe_constraints: d.n_safe,
        safe_gradient_nonzeros: nz.safe_gradients,
        a_nonzeros: nz.a,
        b_nonzeros: nz.b,
        solver_written: nz.written,
        max_subproblems: b.max_subproblems,
        max_iterations_per_subproblem: settings.solver.max_iter,
        max_iterations: b.max_iterations,
        flops_per_iteration: b.flops_per_iteration,
        flops_per_iteration_generic: generic.flops_per_iteration,
        flops_per_iteration_dense: dense.flops_per_iteration,
        reach_test_flops: b.reach_flops,
        warm_step_flops: b.warm_flops,
        max_flops: b.max_flops(),
        flops_per_second: rate,
        gflops: rate / 1e9,
        max_step_seconds: period.max_seconds,
        dt: period.dt,
        period_fraction: period.period_fraction(),
        fits_period: period.fits_period(),
        arrival,
        workspace_bytes: 8 * mpcbf_runtime::workspace_len(d),
        goals,
    };
    if json {
        match serde_json::to_string_pretty(&r) {
            Ok(s) => println!("{s}"),
            Err(e) => {
                eprintln!("error: cannot serialize the budget: {e}");
                return Err(ExitCode::from(2));
            }
        }
        return Ok(());
    }
    print_text(&r, &settings, d, &period, compiled.as_ref());
    Ok(())
}

/// The text `budget` prints without `--json`.
fn print_text(
    r: &Report,
    settings: &Settings,
    d: mpcbf_runtime::Dims,
    period: &StepBudget,
    compiled: Option<&mpcbf_codegen::Compiled>,
) {
    let count = |k: usize, w: &str| format!("{k} {w}{}", if k == 1 { "" } else { "s" });
    println!(
        "worst case of one step of {} ({}, {}, N = {}, {})",
        r.spec,
        count(r.states, "state"),
        count(r.inputs, "input"),
        r.horizon,
        count(r.sets, "set")
    );
    println!(
        "  subproblems          at most {} ({} sets × {} SCP rounds + {} best-effort rounds)",
        r.max_subproblems,
        r.sets,
        settings.scp_iters.max(1),
        settings.scp_iters.max(1)
    );
    println!(
        "  iterations           at most {} ({} per subproblem)",
        r.max_iterations, r.max_iterations_per_subproblem
    );
    println!(
        "  flops per iteration  {} ({} nonzeros in the safe-set gradients, {} in A_d, {} in B_d; {} if all were dense)",
        r.flops_per_iteration,
        r.safe_gradient_nonzeros,
        r.a_nonzeros,
        r.b_nonzeros,
        r.flops_per_iteration_dense
    );
    if r.solver_written {
        println!(
            "  generated solver     products with A_d and B_d written out; {} flops per iteration with the generic ones",
            r.flops_per_iteration_generic
        );
    }
    if r.reach_test_flops > 0 {
        println!(
            "  reachability tests   at most {} flops ({} directions per set)",
            r.reach_test_flops, REACH_ROUNDS
        );
    } else if d.nonlinear {
        println!(
            "  reachability tests   none: with polynomial dynamics every set is solved (the test needs linear ones)"
        );
    } else {
        println!("  reachability tests   none");
    }
    if r.warm_step_flops > 0 {
        println!(
            "  warm step            at most {} flops (tried before the interior point, which runs when it is refused)",
            r.warm_step_flops
        );
    }
    println!("  flops per step       at most {}", r.max_flops);
    println!(
        "  step time            at most {} at {} Gflop/s sustained",
        seconds(r.max_step_seconds),
        num(r.gflops)
    );
    println!("  control period       {}", period.verdict());
    println!("storage");
    println!("  workspace            {} bytes", r.workspace_bytes);
    for g in &r.goals {
        println!(
            "  goal {:<15} {} bytes of route and follower tables",
            g.goal, g.table_bytes
        );
    }
    if let Some(c) = compiled.filter(|c| c.graph.next.len() > 1) {
        println!("arrival bounds (route follower, nominal model; docs/routing.md \"Arrival\"):");
        for line in c.graph.arrival_lines(&c.lowered) {
            println!("  {line}");
        }
        for (name, g) in &c.graph.goals {
            println!("arrival bounds toward goal {name}:");
            for line in g.arrival_lines(&c.lowered) {
                println!("  {line}");
            }
        }
    }
}

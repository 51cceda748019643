//! `compare`: every controller on every scenario of a spec, as one table
//! in Markdown and JSON.

use serde::Serialize;

use crate::closed_loop::{Kind, Options, RunReport, Start, Trace, run};
use crate::parallel::{self, Progress};
use mpcbf_codegen::Compiled;

/// The comparison of one spec.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// The spec's system name.
    pub system: String,
    /// The goal tolerance used.
    pub goal_tol: f64,
    /// One row per controller and start, starts in order, controllers in
    /// the order of [`Kind::ALL`].
    pub runs: Vec<RunReport>,
}

/// Runs every kind in `kinds` from every start, in parallel; `progress` is
/// called after each run with (done, total). Returns the table and the
/// traces in the order start by start, kind by kind.
pub fn compare(
    c: &Compiled,
    starts: &[Start],
    kinds: &[Kind],
    opts: &Options,
    progress: Progress<'_>,
) -> (Comparison, Vec<Trace>) {
    let jobs: Vec<(&Start, Kind)> = starts
        .iter()
        .flat_map(|s| kinds.iter().map(move |k| (s, *k)))
        .collect();
    let (runs, traces) = parallel::map(&jobs, |(start, kind)| run(c, *kind, start, opts), progress)
        .into_iter()
        .unzip();
    (
        Comparison {
            system: c.problem.name.clone(),
            goal_tol: opts.goal_tol,
            runs,
        },
        traces,
    )
}

/// The table in Markdown.
pub fn markdown(c: &Comparison) -> String {
    let mut s = String::new();
    s.push_str(
        "| start | controller | N | goal reached (step) | cost | violations | min margin | infeasible steps | solve median / max (µs) |\n",
    );
    s.push_str("|---|---|---:|---|---:|---:|---:|---:|---:|\n");
    for r in &c.runs {
        let label = if r.mode == "filter" {
            format!("{} (filter)", r.controller)
        } else {
            r.controller.clone()
        };
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.3} | {} | {:.4} | {} | {:.0} / {:.0} |\n",
            r.start,
            label,
            r.horizon,
            r.goal_reached_at
                .map_or_else(|| "no".to_string(), |k| format!("yes ({k})")),
            r.cost,
            r.violations,
            r.min_margin,
            r.infeasible_steps,
            r.solve_time.median_us,
            r.solve_time.max_us,
        ));
    }
    // The islands of the runs that followed a route through the island
    // graph, where the table alone would not say how the goal was reached.
    let routed: Vec<_> = c.runs.iter().filter(|r| !r.waypoints.is_empty()).collect();
    if !routed.is_empty() {
        s.push_str("\nRoutes over the island graph (the terminal sets the plans ended in):\n");
        for r in routed {
            s.push_str(&format!(
                "- {}, {}: {}\n",
                r.start,
                r.controller,
                r.islands.join(" → ")
            ));
        }
    }
    // On the continuous plant, how far it strayed from the model the
    // controller planned with and the certificate covers.
    let continuous: Vec<&RunReport> = c.runs.iter().filter(|r| r.plant == "continuous").collect();
    if let Some(gap) = continuous.iter().map(|r| r.plant_gap).reduce(f64::max) {
        let between: usize = continuous
            .iter()
            .map(|r| r.violations_between_samples)
            .sum();
        let covered = if continuous.iter().all(|r| r.plant_certified) {
            "the certificate covers this plant (plant = continuous)"
        } else {
            "the certificate covers the model, not this plant (add `plant = continuous` to the discretization)"
        };
        s.push_str(&format!(
            "\nPlant: the continuous-time field (RK4); the largest one-step gap to the discrete-time model was {gap:.3e} (‖·‖∞); {between} samples left the safe set between samples; {covered}.\n"
        ));
    }
    s
}

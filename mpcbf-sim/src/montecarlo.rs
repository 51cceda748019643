//! MPCBF from random safe starts: violations (all, and under certified
//! inputs), recursive feasibility, goal reach and the solve-time
//! distribution. The report is a public JSON contract (docs/simulate.md).

use mpcbf_codegen::Compiled;
use mpcbf_dsl::problem::Mode;
use mpcbf_runtime::Status;
use serde::Serialize;

use crate::closed_loop::{Kind, Options, Start, run};
use crate::parallel::{self, Progress};
use crate::region;

/// The JSON of `montecarlo`.
#[derive(Debug, Clone, Serialize)]
pub struct MonteCarlo {
    /// The system.
    pub system: String,
    /// Runs made (fewer than asked only if safe starts were too rare).
    pub runs: usize,
    /// The seed of the starts.
    pub seed: u64,
    /// Control steps per run.
    pub steps: usize,
    /// Unsafe states over all runs.
    pub violations: usize,
    /// Unsafe states right after a certified input (`optimal`, `fallback`,
    /// `backup_law`, `follower`): what Theorem 2 rules out on the exact model.
    pub violations_under_certified_inputs: usize,
    /// On the continuous plant: samples whose path left the safe set at
    /// some RK4 substep, where the sample's input was certified and its
    /// start was covered too (reached by a certified input, or inside an
    /// island): what `plant = continuous` rules out.
    pub violations_between_samples_under_certified_inputs: usize,
    /// Whether the certificate covers the plant the runs used (see
    /// `RunReport::plant_certified`).
    pub plant_certified: bool,
    /// Runs in which some step verified a plan.
    pub runs_with_a_verified_plan: usize,
    /// Of those, runs in which every step from the first verified plan on
    /// verified a new one.
    pub recursively_feasible_runs: usize,
    /// `recursively_feasible_runs / runs_with_a_verified_plan`.
    pub recursive_feasibility_rate: f64,
    /// Runs that reached the goal.
    pub goal_reached_runs: usize,
    /// `goal_reached_runs / runs`.
    pub goal_reach_rate: f64,
    /// Wall-clock solve time per step, µs.
    pub solve_us: Percentiles,
    /// Every step's solve time, µs, for the histogram.
    #[serde(skip)]
    pub times: Vec<f64>,
}

/// Percentiles of a distribution.
#[derive(Debug, Clone, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

/// The `q`-quantile of sorted values by the nearest rank (0 when empty).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// A margin below zero, or NaN, is unsafe.
fn unsafe_margin(m: f64) -> bool {
    !(m >= 0.0)
}

/// Whether an input came with a guarantee on the exact model.
fn certified(s: &Status) -> bool {
    s.is_certified()
}

/// MPCBF from `runs` random safe starts drawn with `seed`, `steps` steps
/// each, in parallel. `progress(done, total)` is called after each run.
pub fn run_many(
    c: &Compiled,
    runs: usize,
    seed: u64,
    steps: usize,
    opts: &Options,
    progress: Progress<'_>,
) -> MonteCarlo {
    let (problem, cert) = (&c.problem, &c.certificate);
    let bounds = region::bounds(problem, cert);
    let starts = region::random_safe_starts(problem, &bounds, runs, seed);
    let opts = Options {
        plan_every: 0,
        ..opts.clone()
    };
    let mut times = Vec::new();
    let (mut violations, mut certified_violations, mut between) = (0, 0, 0);
    let mut plant_certified = true;
    let (mut verified, mut feasible, mut reached) = (0, 0, 0);
    let labelled: Vec<(usize, &Vec<f64>)> = starts.iter().enumerate().collect();
    let finished = parallel::map(
        &labelled,
        |(i, x0)| {
            let start = Start {
                label: format!("mc{i}"),
                x0: (*x0).clone(),
                mode: Mode::Controller,
                u_ref: None,
                steps,
                steering: Default::default(),
            };
            run(c, Kind::Mpcbf, &start, &opts)
        },
        progress,
    );
    // Tallied in the order of the starts, so the report does not depend on
    // which thread finished first.
    for (r, t) in finished {
        violations += r.violations;
        // Theorem 2's claim: an input from a verified plan (or a set's law)
        // keeps the exact model safe.
        certified_violations += t
            .statuses
            .iter()
            .zip(&t.margins[1..])
            .filter(|(s, m)| certified(s) && unsafe_margin(**m))
            .count();
        // The path of sample k is covered when its input is certified and
        // its start was: reached by a certified input, or inside an island
        // (docs/robust.md, "plant = continuous").
        between += (0..t.between.len())
            .filter(|&k| {
                let start_covered =
                    (k > 0 && certified(&t.statuses[k - 1])) || t.h[k].iter().any(|h| *h >= 0.0);
                certified(&t.statuses[k]) && start_covered && unsafe_margin(t.between[k])
            })
            .count();
        plant_certified &= r.plant_certified;
        if let Some(first) = t
            .statuses
            .iter()
            .position(|s| matches!(s, Status::Optimal { .. }))
        {
            verified += 1;
            if t.statuses[first..]
                .iter()
                .all(|s| matches!(s, Status::Optimal { .. }))
            {
                feasible += 1;
            }
        }
        reached += usize::from(r.goal_reached_at.is_some());
        times.extend_from_slice(&t.solve_us);
    }
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    let n = starts.len().max(1) as f64;
    MonteCarlo {
        system: problem.name.clone(),
        runs: starts.len(),
        seed,
        steps,
        violations,
        violations_under_certified_inputs: certified_violations,
        violations_between_samples_under_certified_inputs: between,
        plant_certified,
        runs_with_a_verified_plan: verified,
        recursively_feasible_runs: feasible,
        recursive_feasibility_rate: feasible as f64 / (verified.max(1)) as f64,
        goal_reached_runs: reached,
        goal_reach_rate: reached as f64 / n,
        solve_us: Percentiles {
            p50: percentile(&sorted, 0.5),
            p90: percentile(&sorted, 0.9),
            p99: percentile(&sorted, 0.99),
            max: sorted.last().copied().unwrap_or(0.0),
        },
        times,
    }
}

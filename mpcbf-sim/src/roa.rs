//! The region-of-attraction map: every controller from a grid of starts
//! over the first two states (the others at the goal), and how each run
//! ended. The report is a public JSON contract (docs/simulate.md).

use mpcbf_codegen::Compiled;
use mpcbf_dsl::problem::Mode;
use serde::Serialize;

use crate::closed_loop::{Kind, Options, Start, run};
use crate::parallel::{self, Progress};
use crate::region::{self, Bounds};

/// How a start of the map ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// The start is outside the safe set; not simulated.
    Unsafe,
    /// Stayed safe and reached the goal.
    Reached,
    /// Stayed safe, did not reach the goal.
    Safe,
    /// Left the safe set.
    Violated,
}

impl Outcome {
    /// The name in the JSON report.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Unsafe => "unsafe_start",
            Outcome::Reached => "reached",
            Outcome::Safe => "safe",
            Outcome::Violated => "violated",
        }
    }
}

/// The JSON of `roa`.
#[derive(Debug, Clone, Serialize)]
pub struct RoaReport {
    /// The system.
    pub system: String,
    /// Grid points per axis.
    pub grid: usize,
    /// The sampled box.
    pub bounds: Bounds,
    /// Control steps per run.
    pub steps: usize,
    /// One row per controller, in [`Kind::ALL`] order.
    pub controllers: Vec<RoaRow>,
}

/// One controller's map.
#[derive(Debug, Clone, Serialize)]
pub struct RoaRow {
    /// The controller's name.
    pub controller: String,
    /// Starts that stayed safe and reached the goal.
    pub reached: usize,
    /// Starts that stayed safe without reaching it.
    pub safe: usize,
    /// Starts that left the safe set.
    pub violated: usize,
    /// Grid points outside the safe set (not simulated).
    pub unsafe_starts: usize,
    /// Every grid point's outcome, row by row (`x` fastest).
    pub cells: Vec<&'static str>,
    /// The same as values, for plots.
    #[serde(skip)]
    pub outcomes: Vec<Outcome>,
}

/// Runs every controller from every safe point of a `g × g` grid (`g` at
/// least 2) for `steps` steps, in parallel. `progress(done, total)` is
/// called after each run.
pub fn map(
    c: &Compiled,
    g: usize,
    steps: usize,
    opts: &Options,
    progress: Progress<'_>,
) -> RoaReport {
    let g = g.max(2);
    let (problem, cert) = (&c.problem, &c.certificate);
    let bounds = region::bounds(problem, cert);
    let points = region::grid(problem, &bounds, g);
    let opts = Options {
        plan_every: 0,
        ..opts.clone()
    };
    // Every (controller, safe grid point) is one independent run.
    let jobs: Vec<(Kind, &Vec<f64>)> = Kind::ALL
        .iter()
        .flat_map(|k| points.iter().filter(|(_, s)| *s).map(move |(x, _)| (*k, x)))
        .collect();
    let results = parallel::map(
        &jobs,
        |(kind, x)| {
            let start = Start {
                label: "grid".to_string(),
                x0: (*x).clone(),
                mode: Mode::Controller,
                u_ref: None,
                steps,
                steering: Default::default(),
            };
            let (r, _) = run(c, *kind, &start, &opts);
            if r.violations > 0 {
                Outcome::Violated
            } else if r.goal_reached_at.is_some() {
                Outcome::Reached
            } else {
                Outcome::Safe
            }
        },
        progress,
    );
    let mut results = results.into_iter();
    let mut controllers = Vec::new();
    for kind in Kind::ALL {
        let outcomes: Vec<Outcome> = points
            .iter()
            // The runs come back in job order: each safe point takes the next.
            .map(|(_, safe)| {
                if *safe {
                    results.next().unwrap_or(Outcome::Unsafe)
                } else {
                    Outcome::Unsafe
                }
            })
            .collect();
        let count = |o: Outcome| outcomes.iter().filter(|c| **c == o).count();
        controllers.push(RoaRow {
            controller: kind.name().to_string(),
            reached: count(Outcome::Reached),
            safe: count(Outcome::Safe),
            violated: count(Outcome::Violated),
            unsafe_starts: count(Outcome::Unsafe),
            cells: outcomes.iter().map(|o| o.name()).collect(),
            outcomes,
        });
    }
    RoaReport {
        system: problem.name.clone(),
        grid: g,
        bounds,
        steps,
        controllers,
    }
}

//! The simulation commands: `simulate`, `compare`, `roa`, `montecarlo`.
//! Argument handling, printing, files and the progress bar live here; the
//! runs and the plots are `mpcbf_codegen::sim` and `mpcbf_codegen::plot`.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use mpcbf_codegen::certificate::{Certificate, Verified};
use mpcbf_codegen::plot::{self, Outcome, Series};
use mpcbf_codegen::sim::{self, Kind, Options, RunReport, Start, region};
use mpcbf_dsl::Problem;
use mpcbf_dsl::model::Mode;
use mpcbf_runtime::Status;
use serde::Serialize;

use super::{ControllerArg, ModeArg, SimArgs};

/// A progress bar on stderr, shown only on a terminal and only once a job
/// has run for a second.
struct Progress {
    start: Instant,
    last: Instant,
    tty: bool,
    shown: bool,
    what: &'static str,
}

impl Progress {
    fn new(what: &'static str) -> Self {
        let now = Instant::now();
        Progress {
            start: now,
            last: now,
            tty: std::io::stderr().is_terminal(),
            shown: false,
            what,
        }
    }

    fn update(&mut self, done: usize, total: usize) {
        let now = Instant::now();
        if !self.tty
            || now - self.start < Duration::from_secs(1)
            || (now - self.last < Duration::from_millis(100) && done < total)
        {
            return;
        }
        self.last = now;
        self.shown = true;
        let width = 30;
        let filled = (done * width).checked_div(total).unwrap_or(width);
        let mut err = std::io::stderr();
        let _ = write!(
            err,
            "\r{} [{}{}] {done}/{total} ({:.0} s)",
            self.what,
            "#".repeat(filled),
            " ".repeat(width - filled),
            (now - self.start).as_secs_f64()
        );
        let _ = err.flush();
    }

    fn finish(&self) {
        if self.shown {
            eprintln!();
        }
    }
}

/// Loads the spec and its verified certificate (reused or synthesized).
fn setup(spec: &Path) -> Result<(Problem, Verified<Certificate>), ExitCode> {
    let problem = mpcbf_codegen::load(spec).map_err(super::fail)?;
    let cert_path = mpcbf_codegen::certificate::path_for(spec);
    match mpcbf_codegen::certify(&problem, Some(&cert_path), &Default::default()) {
        Ok((cert, _, _)) => Ok((problem, cert)),
        Err(e) => {
            eprintln!("error: {}: {e}", spec.display());
            Err(ExitCode::from(1))
        }
    }
}

fn options(sim: &SimArgs) -> Options {
    Options {
        goal_tol: sim.goal_tol,
        long_horizon: sim.long_horizon,
        disturbance: sim.disturbance,
        seed: sim.disturbance_seed,
        ..Options::default()
    }
}

fn print_json<T: Serialize>(v: &T) -> Result<(), ExitCode> {
    match serde_json::to_string_pretty(v) {
        Ok(s) => {
            println!("{s}");
            Ok(())
        }
        Err(e) => {
            eprintln!("error: cannot serialize: {e}");
            Err(ExitCode::from(2))
        }
    }
}

fn write_file(dir: &Path, name: &str, text: &str) -> Result<PathBuf, ExitCode> {
    let path = dir.join(name);
    std::fs::create_dir_all(dir)
        .and_then(|_| std::fs::write(&path, text))
        .map_err(|e| {
            eprintln!("error: cannot write {}: {e}", path.display());
            ExitCode::from(2)
        })?;
    Ok(path)
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect()
}

/// `mpcbf-gen simulate`.
pub fn simulate(
    spec: &Path,
    x0: &[f64],
    controller: ControllerArg,
    mode: Option<ModeArg>,
    u_ref: &[f64],
    args: &SimArgs,
) -> Result<(), ExitCode> {
    let (problem, cert) = setup(spec)?;
    let n = problem.n();
    let mut starts = if x0.is_empty() {
        sim::scenarios(&problem)
    } else {
        if x0.len() % n != 0 {
            eprintln!(
                "error: --x0 takes {n} comma-separated values per start ({}), got {}",
                problem.states.join(", "),
                x0.len()
            );
            return Err(ExitCode::from(2));
        }
        x0.chunks(n)
            .map(|x| Start {
                label: "x0".to_string(),
                x0: x.to_vec(),
                mode: Mode::Controller,
                u_ref: None,
                steps: 200,
            })
            .collect()
    };
    if !u_ref.is_empty() && u_ref.len() != problem.m() {
        eprintln!(
            "error: --u-ref takes {} comma-separated values ({})",
            problem.m(),
            problem.inputs.join(", ")
        );
        return Err(ExitCode::from(2));
    }
    let kind = match controller {
        ControllerArg::Mpcbf | ControllerArg::Filter => Kind::Mpcbf,
        ControllerArg::Classic => Kind::Classic,
        ControllerArg::ClassicLong => Kind::ClassicLong,
        ControllerArg::Cbf => Kind::Cbf,
    };
    for s in &mut starts {
        if let Some(k) = args.steps {
            s.steps = k;
        }
        if controller == ControllerArg::Filter {
            s.mode = Mode::Filter;
        }
        match mode {
            Some(ModeArg::Controller) => s.mode = Mode::Controller,
            Some(ModeArg::Filter) => s.mode = Mode::Filter,
            None => {}
        }
        if !u_ref.is_empty() {
            s.u_ref = Some(u_ref.to_vec());
        }
        if problem.safe_margin(&s.x0) < 0.0 {
            eprintln!(
                "warning: start {} {:?} is outside the safe set",
                s.label, s.x0
            );
        }
    }
    let opts = options(args);
    let mut progress = Progress::new("simulating");
    let (cmp, traces) =
        sim::compare::compare(&problem, &cert, &starts, &[kind], &opts, &mut |d, t| {
            progress.update(d, t)
        });
    progress.finish();
    if args.json {
        print_json(&cmp.runs)?;
    } else {
        print!("{}", sim::compare::markdown(&cmp));
    }
    if let Some(dir) = &args.out {
        write_run_plots(&problem, &cert, dir, &cmp.runs, &traces)?;
        write_file(
            dir,
            "runs.json",
            &serde_json::to_string_pretty(&cmp.runs).unwrap_or_default(),
        )?;
    }
    Ok(())
}

fn write_run_plots(
    problem: &Problem,
    cert: &Verified<Certificate>,
    dir: &Path,
    runs: &[RunReport],
    traces: &[sim::Trace],
) -> Result<(), ExitCode> {
    let bounds = region::bounds(problem, cert);
    for (r, t) in runs.iter().zip(traces) {
        let stem = format!("{}-{}", slug(&r.start), r.controller);
        let title = format!("{}: {} from {}", problem.name, r.controller, r.start);
        let series = [Series {
            label: format!("{} ({})", r.controller, r.start),
            trace: t,
        }];
        write_file(
            dir,
            &format!("{stem}-phase.svg"),
            &plot::phase(problem, cert, &bounds, &series, &title),
        )?;
        write_file(
            dir,
            &format!("{stem}-timeseries.svg"),
            &plot::timeseries(problem, t, &title),
        )?;
    }
    let series: Vec<Series<'_>> = runs
        .iter()
        .zip(traces)
        .map(|(r, t)| Series {
            label: format!("{} ({})", r.controller, r.start),
            trace: t,
        })
        .collect();
    let path = write_file(
        dir,
        "phase.svg",
        &plot::phase(
            problem,
            cert,
            &bounds,
            &series,
            &format!("{}: closed loops", problem.name),
        ),
    )?;
    eprintln!("wrote plots to {}", path.parent().unwrap_or(dir).display());
    Ok(())
}

/// `mpcbf-gen compare`.
pub fn compare(spec: &Path, args: &SimArgs) -> Result<(), ExitCode> {
    let (problem, cert) = setup(spec)?;
    let mut starts = sim::scenarios(&problem);
    if let Some(k) = args.steps {
        starts.iter_mut().for_each(|s| s.steps = k);
    }
    let opts = options(args);
    let mut progress = Progress::new("comparing");
    let (cmp, traces) =
        sim::compare::compare(&problem, &cert, &starts, &Kind::ALL, &opts, &mut |d, t| {
            progress.update(d, t)
        });
    progress.finish();
    let md = sim::compare::markdown(&cmp);
    if args.json {
        print_json(&cmp)?;
    } else {
        print!("{md}");
    }
    if let Some(dir) = &args.out {
        write_file(dir, "compare.md", &md)?;
        write_file(
            dir,
            "compare.json",
            &serde_json::to_string_pretty(&cmp).unwrap_or_default(),
        )?;
        let bounds = region::bounds(&problem, &cert);
        for start in &starts {
            let series: Vec<Series<'_>> = cmp
                .runs
                .iter()
                .zip(&traces)
                .filter(|(r, _)| r.start == start.label)
                .map(|(r, t)| Series {
                    label: r.controller.clone(),
                    trace: t,
                })
                .collect();
            let title = format!("{}: {}", problem.name, start.label);
            write_file(
                dir,
                &format!("{}-compare.svg", slug(&start.label)),
                &plot::phase(&problem, &cert, &bounds, &series, &title),
            )?;
            write_file(
                dir,
                &format!("{}-margins.svg", slug(&start.label)),
                &plot::margins(&series, &title),
            )?;
        }
        eprintln!(
            "wrote compare.md, compare.json and plots to {}",
            dir.display()
        );
    }
    Ok(())
}

/// The JSON of `roa`.
#[derive(Serialize)]
struct RoaReport {
    system: String,
    grid: usize,
    bounds: Vec<(f64, f64)>,
    steps: usize,
    controllers: Vec<RoaRow>,
}

#[derive(Serialize)]
struct RoaRow {
    controller: String,
    reached: usize,
    safe: usize,
    violated: usize,
    unsafe_starts: usize,
    cells: Vec<&'static str>,
}

/// `mpcbf-gen roa`.
pub fn roa(spec: &Path, g: usize, args: &SimArgs) -> Result<(), ExitCode> {
    let (problem, cert) = setup(spec)?;
    let g = g.max(2);
    let bounds = region::bounds(&problem, &cert);
    let points = region::grid(&problem, &bounds, g);
    let steps = args.steps.unwrap_or(150);
    let opts = Options {
        plan_every: 0,
        ..options(args)
    };
    let total = points.iter().filter(|(_, s)| *s).count() * Kind::ALL.len();
    let mut progress = Progress::new("region of attraction");
    let mut done_runs = 0;
    let mut rows = Vec::new();
    let mut panels = Vec::new();
    for kind in Kind::ALL {
        let mut cells = Vec::with_capacity(points.len());
        for (x, safe) in &points {
            if !safe {
                cells.push(Outcome::Unsafe);
                continue;
            }
            let start = Start {
                label: "grid".to_string(),
                x0: x.clone(),
                mode: Mode::Controller,
                u_ref: None,
                steps,
            };
            let (r, _) = sim::run(&problem, &cert, kind, &start, &opts);
            cells.push(if r.violations > 0 {
                Outcome::Violated
            } else if r.goal_reached_at.is_some() {
                Outcome::Reached
            } else {
                Outcome::Safe
            });
            done_runs += 1;
            progress.update(done_runs, total);
        }
        let count = |o: Outcome| cells.iter().filter(|c| **c == o).count();
        rows.push(RoaRow {
            controller: kind.name().to_string(),
            reached: count(Outcome::Reached),
            safe: count(Outcome::Safe),
            violated: count(Outcome::Violated),
            unsafe_starts: count(Outcome::Unsafe),
            cells: cells
                .iter()
                .map(|c| match c {
                    Outcome::Unsafe => "unsafe_start",
                    Outcome::Reached => "reached",
                    Outcome::Safe => "safe",
                    Outcome::Violated => "violated",
                })
                .collect(),
        });
        panels.push((kind.name().to_string(), cells));
    }
    progress.finish();
    let report = RoaReport {
        system: problem.name.clone(),
        grid: g,
        bounds: bounds.clone(),
        steps,
        controllers: rows,
    };
    if args.json {
        print_json(&report)?;
    } else {
        println!("| controller | safe, reached goal | safe | left the safe set |");
        println!("|---|---:|---:|---:|");
        for r in &report.controllers {
            println!(
                "| {} | {} | {} | {} |",
                r.controller, r.reached, r.safe, r.violated
            );
        }
    }
    if let Some(dir) = &args.out {
        let title = format!(
            "{}: region of attraction, {g}×{g} starts, {steps} steps",
            problem.name
        );
        write_file(
            dir,
            "roa.svg",
            &plot::roa(&problem, &bounds, g, &panels, &title),
        )?;
        write_file(
            dir,
            "roa.json",
            &serde_json::to_string_pretty(&report).unwrap_or_default(),
        )?;
        eprintln!("wrote roa.svg and roa.json to {}", dir.display());
    }
    Ok(())
}

/// The JSON of `montecarlo`.
#[derive(Serialize)]
struct MonteCarlo {
    system: String,
    runs: usize,
    seed: u64,
    steps: usize,
    violations: usize,
    violations_under_certified_inputs: usize,
    runs_with_a_verified_plan: usize,
    recursively_feasible_runs: usize,
    recursive_feasibility_rate: f64,
    goal_reached_runs: usize,
    goal_reach_rate: f64,
    solve_us: Percentiles,
}

#[derive(Serialize)]
struct Percentiles {
    p50: f64,
    p90: f64,
    p99: f64,
    max: f64,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// A margin below zero, or NaN, is unsafe.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn unsafe_margin(m: f64) -> bool {
    !(m >= 0.0)
}

/// `mpcbf-gen montecarlo`.
pub fn montecarlo(spec: &Path, runs: usize, seed: u64, args: &SimArgs) -> Result<(), ExitCode> {
    let (problem, cert) = setup(spec)?;
    let bounds = region::bounds(&problem, &cert);
    let starts = region::random_safe_starts(&problem, &bounds, runs, seed);
    let steps = args.steps.unwrap_or(150);
    let opts = Options {
        plan_every: 0,
        ..options(args)
    };
    let mut progress = Progress::new("monte carlo");
    let mut times = Vec::new();
    let (mut violations, mut certified_violations) = (0, 0);
    let (mut verified, mut feasible, mut reached) = (0, 0, 0);
    for (i, x0) in starts.iter().enumerate() {
        let start = Start {
            label: format!("mc{i}"),
            x0: x0.clone(),
            mode: Mode::Controller,
            u_ref: None,
            steps,
        };
        let (r, t) = sim::run(&problem, &cert, Kind::Mpcbf, &start, &opts);
        violations += r.violations;
        // Theorem 2's claim: an input from a verified plan (or a set's law)
        // keeps the exact model safe.
        certified_violations += t
            .statuses
            .iter()
            .zip(&t.margins[1..])
            .filter(|(s, m)| {
                matches!(
                    s,
                    Status::Optimal { .. } | Status::Fallback { .. } | Status::BackupLaw { .. }
                ) && unsafe_margin(**m)
            })
            .count();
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
        progress.update(i + 1, starts.len());
    }
    progress.finish();
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    let n = starts.len().max(1) as f64;
    let report = MonteCarlo {
        system: problem.name.clone(),
        runs: starts.len(),
        seed,
        steps,
        violations,
        violations_under_certified_inputs: certified_violations,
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
    };
    if args.json {
        print_json(&report)?;
    } else {
        println!(
            "{}: {} random safe starts (seed {seed}), {steps} steps each",
            report.system, report.runs
        );
        println!(
            "  safety violations: {} ({} under certified inputs)",
            report.violations, report.violations_under_certified_inputs
        );
        println!(
            "  recursive feasibility: {} of {} runs with a verified plan ({:.1} %)",
            report.recursively_feasible_runs,
            report.runs_with_a_verified_plan,
            100.0 * report.recursive_feasibility_rate
        );
        println!(
            "  goal reached: {} runs ({:.1} %)",
            report.goal_reached_runs,
            100.0 * report.goal_reach_rate
        );
        println!(
            "  solve time: median {:.1} µs, p90 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
            report.solve_us.p50, report.solve_us.p90, report.solve_us.p99, report.solve_us.max
        );
    }
    if let Some(dir) = &args.out {
        let title = format!(
            "{}: MPCBF solve time per step, {} runs",
            problem.name, report.runs
        );
        write_file(
            dir,
            "montecarlo-solve-times.svg",
            &plot::histogram(&times, 40, "µs per step", &title),
        )?;
        write_file(
            dir,
            "montecarlo.json",
            &serde_json::to_string_pretty(&report).unwrap_or_default(),
        )?;
        eprintln!(
            "wrote montecarlo.json and montecarlo-solve-times.svg to {}",
            dir.display()
        );
    }
    Ok(())
}

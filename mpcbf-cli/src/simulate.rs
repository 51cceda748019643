//! The simulation commands: `simulate`, `compare`, `roa`, `montecarlo`.
//! Arguments, printing, files and the progress bar live here; the runs,
//! their tallies and the plots are `mpcbf_sim`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use mpcbf_codegen::Compiled;
use mpcbf_dsl::problem::Mode;
use mpcbf_sim::plot::{self, Series};
use mpcbf_sim::{Draw, Kind, Options, Plant, RunReport, Start, montecarlo, region, roa};
use serde::Serialize;

use super::args::DisturbanceArg;
use super::{ControllerArg, DrawArg, FormatArg, ModeArg, PlantArg, SimArgs};

/// A progress bar on stderr. indicatif draws it only on a terminal; it
/// appears once a job has run for a second, so quick runs print nothing.
#[derive(Clone)]
pub(crate) struct Progress {
    bar: ProgressBar,
}

impl Progress {
    pub(crate) fn new(what: &'static str) -> Self {
        let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr_with_hz(10));
        bar.set_style(
            ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("#> "),
        );
        bar.set_message(what);
        Progress { bar }
    }

    pub(crate) fn update(&self, done: usize, total: usize) {
        if self.bar.elapsed() < Duration::from_secs(1) && done < total {
            return;
        }
        self.bar.set_length(total as u64);
        self.bar.set_position(done as u64);
    }

    /// Prints `note: {line}` on stderr, above the bar if one is drawn, and
    /// whether or not stderr is a terminal; like the bar, only once the job
    /// has run for a second, so quick runs print nothing.
    pub(crate) fn note(&self, line: &str) {
        if self.bar.elapsed() >= Duration::from_secs(1) {
            self.bar.suspend(|| eprintln!("note: {line}"));
        }
    }

    pub(crate) fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// Loads and compiles the spec with its verified certificate (reused or
/// synthesized): once per command, the island graph's probes included.
fn setup(spec: &Path) -> Result<Compiled, ExitCode> {
    let problem = mpcbf_codegen::load(spec).map_err(super::fail)?;
    super::compile_announced(spec, problem)
}

/// The simulation options, or an error if `--disturbance spec` names a
/// box the spec does not declare.
fn options(sim: &SimArgs, problem: &mpcbf_dsl::Problem) -> Result<Options, ExitCode> {
    let (disturbance, from_spec) = match sim.disturbance {
        DisturbanceArg::Bound(d) => (d, false),
        DisturbanceArg::Spec if problem.disturbance.is_some() => (0.0, true),
        DisturbanceArg::Spec => {
            eprintln!(
                "error: --disturbance spec: the spec declares no disturbance; add a `disturbance {{ … }}` section or give a bound, e.g. --disturbance 0.001"
            );
            return Err(ExitCode::from(2));
        }
    };
    let plant = match sim.plant {
        PlantArg::Model => Plant::Model,
        PlantArg::Continuous => Plant::Continuous {
            substeps: sim.substeps,
        },
    };
    if let Err(e) = mpcbf_sim::closed_loop::check_plant(problem, plant) {
        eprintln!("error: --plant continuous: {e}");
        return Err(ExitCode::from(2));
    }
    Ok(Options {
        plant,
        goal_tol: sim.goal_tol,
        long_horizon: sim.long_horizon,
        route: !sim.no_route,
        disturbance,
        seed: sim.disturbance_seed,
        from_spec,
        draw: match sim.disturbance_draw {
            DrawArg::Uniform => Draw::Uniform,
            DrawArg::Vertex => Draw::Vertex,
            DrawArg::Adversarial => Draw::Adversarial,
        },
        ..Options::default()
    })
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

fn write_file(dir: &Path, name: &str, contents: impl AsRef<[u8]>) -> Result<PathBuf, ExitCode> {
    let path = dir.join(name);
    std::fs::create_dir_all(dir)
        .and_then(|_| std::fs::write(&path, contents))
        .map_err(|e| {
            eprintln!("error: cannot write {}: {e}", path.display());
            ExitCode::from(2)
        })?;
    Ok(path)
}

/// Writes a figure as `STEM.svg`, or rasterized as `STEM.png`.
fn write_figure(dir: &Path, stem: &str, svg: &str, format: FormatArg) -> Result<PathBuf, ExitCode> {
    match format {
        FormatArg::Svg => write_file(dir, &format!("{stem}.svg"), svg),
        FormatArg::Png => {
            let raster = plot::raster::rasterize(svg).map_err(|e| {
                eprintln!("error: cannot draw {stem}.png: {e}");
                ExitCode::from(2)
            })?;
            write_file(dir, &format!("{stem}.png"), raster.png)
        }
    }
}

/// The file extension of the figures.
fn ext(format: FormatArg) -> &'static str {
    match format {
        FormatArg::Svg => "svg",
        FormatArg::Png => "png",
    }
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect()
}

/// What `mpcbf-gen simulate` runs, beyond the options every simulation
/// command shares.
pub struct Request<'a> {
    /// Start states, `n` values each (empty: the spec's scenarios).
    pub x0: &'a [f64],
    /// The controller.
    pub controller: ControllerArg,
    /// Controller or filter, overriding the scenarios'.
    pub mode: Option<ModeArg>,
    /// The filter's reference input (empty: the scenario's).
    pub u_ref: &'a [f64],
    /// Whether the JSON carries each run's per-step arrays.
    pub trajectory: bool,
    /// The goal every run is sent to from step 0 (`--goal`).
    pub goal: Option<&'a str>,
    /// A CSV file of the reference every run tracks (`--reference`).
    pub reference: Option<&'a Path>,
}

/// The runs as `simulate` writes them in JSON: the summaries, each with
/// its trajectory when asked for.
fn runs_json(
    compiled: &Compiled,
    runs: &[RunReport],
    traces: &[mpcbf_sim::Trace],
    trajectory: bool,
) -> serde_json::Value {
    let value = if trajectory {
        let with: Vec<mpcbf_sim::trajectory::RunWithTrajectory<'_>> = runs
            .iter()
            .zip(traces)
            .map(|(report, t)| mpcbf_sim::trajectory::RunWithTrajectory {
                report,
                trajectory: mpcbf_sim::Trajectory::of(compiled, t),
            })
            .collect();
        serde_json::to_value(with)
    } else {
        serde_json::to_value(runs)
    };
    value.unwrap_or_default()
}

/// Says on stderr which runs had steps slower than the control period on
/// this machine: the loop would have missed its deadline there.
fn warn_overruns(problem: &mpcbf_dsl::Problem, runs: &[RunReport]) {
    let Some(dt) = problem.sampling().seconds() else {
        return;
    };
    for r in runs {
        if let Some(k) = r.steps_over_dt.filter(|k| *k > 0) {
            eprintln!(
                "warning: {} from {}: {k} of {} steps took longer than dt = {} s on this machine \
                 (slowest {}); these are the interpreted model's wall times, and \
                 `mpcbf-gen budget` bounds a generated controller's step against dt",
                r.controller,
                r.start,
                r.steps,
                mpcbf_dsl::display::num(dt),
                mpcbf_sim::report::seconds(r.solve_time.max_us * 1e-6),
            );
        }
    }
}

/// `mpcbf-gen simulate`.
pub fn simulate(spec: &Path, req: &Request<'_>, args: &SimArgs) -> Result<(), ExitCode> {
    let Request {
        x0,
        controller,
        mode,
        u_ref,
        trajectory,
        goal,
        reference,
    } = *req;
    if trajectory && !args.json && args.out.is_none() {
        eprintln!(
            "error: --trajectory adds the per-step arrays to the JSON: give --json (stdout) or --out DIR (runs.json)"
        );
        return Err(ExitCode::from(2));
    }
    let compiled = setup(spec)?;
    let problem = &compiled.problem;
    let n = problem.n();
    let mut starts = if x0.is_empty() {
        mpcbf_sim::scenarios(problem)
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
                steering: Default::default(),
            })
            .collect()
    };
    if let Some(g) = goal {
        if mpcbf_sim::steering::goal_index(problem, g).is_none() {
            let goals = match (&problem.mpc.goals, &problem.mpc.goal_fixed_point) {
                (list, _) if !list.is_empty() => list.join(", "),
                (_, Some(one)) => one.clone(),
                _ => "none: the spec's goal is a state, not a fixed point".to_string(),
            };
            eprintln!(
                "error: --goal {g}: not one of the spec's goals ({goals}); `goals = [...]` in the `mpc` section lists the fixed points a controller may be sent to"
            );
            return Err(ExitCode::from(2));
        }
        for s in &mut starts {
            s.steering.goals = vec![(0, g.to_string())];
        }
    }
    if let Some(path) = reference {
        let r = std::fs::read_to_string(path)
            .map_err(|e| e.to_string())
            .and_then(|text| mpcbf_sim::steering::reference_from_csv(&text, n, problem.m()));
        match r {
            Ok(r) => {
                for s in &mut starts {
                    s.steering.reference = Some(r.clone());
                }
            }
            Err(e) => {
                eprintln!("error: --reference {}: {e}", path.display());
                return Err(ExitCode::from(2));
            }
        }
    }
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
        ControllerArg::MpcbfNominal => Kind::MpcbfNominal,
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
    let opts = options(args, problem)?;
    let progress = Progress::new("simulating");
    let (cmp, traces) = mpcbf_sim::compare::compare(&compiled, &starts, &[kind], &opts, &|d, t| {
        progress.update(d, t)
    });
    progress.finish();
    warn_overruns(problem, &cmp.runs);
    let json = runs_json(&compiled, &cmp.runs, &traces, trajectory);
    if args.json {
        print_json(&json)?;
    } else {
        print!("{}", mpcbf_sim::compare::markdown(&cmp));
    }
    if let Some(dir) = &args.out {
        write_run_plots(&compiled, dir, &cmp.runs, &traces, args.format)?;
        write_file(
            dir,
            "runs.json",
            serde_json::to_string_pretty(&json).unwrap_or_default(),
        )?;
    }
    Ok(())
}

fn write_run_plots(
    compiled: &Compiled,
    dir: &Path,
    runs: &[RunReport],
    traces: &[mpcbf_sim::Trace],
    format: FormatArg,
) -> Result<(), ExitCode> {
    let (problem, cert) = (&compiled.problem, &compiled.certificate);
    let bounds = region::bounds(problem, cert);
    for (r, t) in runs.iter().zip(traces) {
        let stem = format!("{}-{}", slug(&r.start), r.controller);
        let title = format!("{}: {} from {}", problem.name, r.controller, r.start);
        let series = [Series {
            label: format!("{} ({})", r.controller, r.start),
            trace: t,
        }];
        write_figure(
            dir,
            &format!("{stem}-phase"),
            &plot::phase(compiled, &bounds, &series, &title),
            format,
        )?;
        write_figure(
            dir,
            &format!("{stem}-timeseries"),
            &plot::timeseries(compiled, t, &title),
            format,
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
    let path = write_figure(
        dir,
        "phase",
        &plot::phase(
            compiled,
            &bounds,
            &series,
            &format!("{}: closed loops", problem.name),
        ),
        format,
    )?;
    eprintln!("wrote plots to {}", path.parent().unwrap_or(dir).display());
    Ok(())
}

/// `mpcbf-gen compare`.
pub fn compare(spec: &Path, args: &SimArgs) -> Result<(), ExitCode> {
    let compiled = setup(spec)?;
    let problem = &compiled.problem;
    let mut starts = mpcbf_sim::scenarios(problem);
    if let Some(k) = args.steps {
        starts.iter_mut().for_each(|s| s.steps = k);
    }
    let opts = options(args, problem)?;
    let progress = Progress::new("comparing");
    let (cmp, traces) = mpcbf_sim::compare::compare(
        &compiled,
        &starts,
        &Kind::for_problem(problem),
        &opts,
        &|d, t| progress.update(d, t),
    );
    progress.finish();
    let md = mpcbf_sim::compare::markdown(&cmp);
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
            serde_json::to_string_pretty(&cmp).unwrap_or_default(),
        )?;
        let bounds = region::bounds(problem, &compiled.certificate);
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
            write_figure(
                dir,
                &format!("{}-compare", slug(&start.label)),
                &plot::phase(&compiled, &bounds, &series, &title),
                args.format,
            )?;
            write_figure(
                dir,
                &format!("{}-margins", slug(&start.label)),
                &plot::margins(&series, problem.sampling().seconds(), &title),
                args.format,
            )?;
        }
        eprintln!(
            "wrote compare.md, compare.json and plots to {}",
            dir.display()
        );
    }
    Ok(())
}

/// `mpcbf-gen roa`.
pub fn roa(spec: &Path, g: usize, args: &SimArgs) -> Result<(), ExitCode> {
    let compiled = setup(spec)?;
    let problem = &compiled.problem;
    let steps = args.steps.unwrap_or(150);
    let progress = Progress::new("region of attraction");
    let report = roa::map(&compiled, g, steps, &options(args, problem)?, &|d, t| {
        progress.update(d, t)
    });
    progress.finish();
    if args.json {
        print_json(&report)?;
    } else {
        // Every grid point is in one column, so a row adds up to the grid.
        let g = report.grid;
        println!(
            "{}: {g}×{g} starts, {} steps each",
            report.system, report.steps
        );
        println!(
            "| controller | safe, reached goal | safe | left the safe set | start outside the safe set |"
        );
        println!("|---|---:|---:|---:|---:|");
        for r in &report.controllers {
            println!(
                "| {} | {} | {} | {} | {} |",
                r.controller, r.reached, r.safe, r.violated, r.unsafe_starts
            );
        }
    }
    if let Some(dir) = &args.out {
        let g = report.grid;
        let title = format!(
            "{}: region of attraction, {g}×{g} starts, {steps} steps",
            problem.name
        );
        let panels: Vec<(String, Vec<roa::Outcome>)> = report
            .controllers
            .iter()
            .map(|r| (r.controller.clone(), r.outcomes.clone()))
            .collect();
        write_figure(
            dir,
            "roa",
            &plot::roa(problem, &report.bounds, g, &panels, &title),
            args.format,
        )?;
        write_file(
            dir,
            "roa.json",
            serde_json::to_string_pretty(&report).unwrap_or_default(),
        )?;
        eprintln!(
            "wrote roa.{} and roa.json to {}",
            ext(args.format),
            dir.display()
        );
    }
    Ok(())
}

/// `mpcbf-gen montecarlo`.
pub fn montecarlo(spec: &Path, runs: usize, seed: u64, args: &SimArgs) -> Result<(), ExitCode> {
    let compiled = setup(spec)?;
    let problem = &compiled.problem;
    let steps = args.steps.unwrap_or(150);
    let progress = Progress::new("monte carlo");
    let report = montecarlo::run_many(
        &compiled,
        runs,
        seed,
        steps,
        &options(args, problem)?,
        &|d, t| progress.update(d, t),
    );
    progress.finish();
    let continuous = matches!(
        options(args, problem)?.plant,
        mpcbf_sim::Plant::Continuous { .. }
    );
    if args.json {
        print_json(&report)?;
    } else {
        println!(
            "{}: {} random safe starts (seed {seed}), {steps} steps each",
            report.system, report.runs
        );
        if continuous {
            println!(
                "  plant: continuous (RK4); {}",
                if report.plant_certified {
                    "the certificate covers it (plant = continuous)"
                } else {
                    "the certificate covers the model only (add `plant = continuous` to the discretization)"
                }
            );
        }
        println!(
            "  safety violations: {} ({} under certified inputs)",
            report.violations, report.violations_under_certified_inputs
        );
        if continuous {
            println!(
                "  between samples: {} samples under certified inputs left the safe set at an RK4 substep",
                report.violations_between_samples_under_certified_inputs
            );
        }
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
        write_figure(
            dir,
            "montecarlo-solve-times",
            &plot::histogram(&report.times, 40, "µs per step", &title),
            args.format,
        )?;
        write_file(
            dir,
            "montecarlo.json",
            serde_json::to_string_pretty(&report).unwrap_or_default(),
        )?;
        eprintln!(
            "wrote montecarlo.json and montecarlo-solve-times.{} to {}",
            ext(args.format),
            dir.display()
        );
    }
    Ok(())
}

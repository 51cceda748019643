//! `mpcbf-gen`: the command-line front door of the MPCBF compiler.
//! It only parses arguments and prints; the work is in `mpcbf_codegen`
//! (compiling) and `mpcbf_sim` (running).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use mpcbf_codegen::{LoadError, Provenance, load};

mod args;

use mpcbf_sim::report;

/// Compile `.mpcbf` specs into guaranteed-safe MPC controllers.
#[derive(Parser)]
#[command(name = "mpcbf-gen", version, about = "Compile .mpcbf specs into guaranteed-safe MPC controllers (MPCBF).", long_about = None)]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Generate a controller crate from this spec (the main job).
    spec: Option<PathBuf>,
    /// Where to write the crate [default: the spec's directory, `<system>-controller/`].
    #[arg(short = 'o', long = "out")]
    out: Option<PathBuf>,
    /// Where the crate's mpcbf-runtime comes from: `vendored` (a copy of the
    /// runtime this mpcbf-gen was built with, written into the crate as
    /// `mpcbf-runtime/`), `path:P` (or just P), `version:V` or `git:URL`
    /// [default: vendored].
    #[arg(long)]
    runtime: Option<String>,
    /// Overwrite files in the output directory that mpcbf-gen did not
    /// write (without it, such files stop the generation).
    #[arg(long)]
    force: bool,
    /// Also emit the C API: the crate builds as a static library, with
    /// `include/<system>_controller.h` and a C closed-loop example in
    /// `examples/c/` (docs/codegen.md, "C API").
    #[arg(long = "c-api")]
    c_api: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a spec and print a summary (or the problem model as JSON).
    Check {
        /// The spec file.
        spec: PathBuf,
        /// Print the validated problem model as JSON (see docs/json-model.md).
        #[arg(long)]
        json: bool,
    },
    /// Synthesize and verify one invariant set per fixed point.
    Synth(synth::SynthArgs),
    /// Run closed loops on the exact discretized model and report safety,
    /// statuses, goal, cost and solve times.
    Simulate {
        /// The spec file.
        spec: PathBuf,
        /// A start state, comma-separated (repeatable) [default: the spec's scenarios].
        #[arg(long, value_delimiter = ',', num_args = 1, allow_hyphen_values = true, action = clap::ArgAction::Append, value_parser = args::finite)]
        x0: Vec<f64>,
        /// The controller.
        #[arg(long, value_enum, default_value_t = ControllerArg::Mpcbf)]
        controller: ControllerArg,
        /// Controller or filter [default: each scenario's mode; controller for --x0].
        #[arg(long, value_enum)]
        mode: Option<ModeArg>,
        /// The reference input a filter filters, comma-separated
        /// [default: the scenario's, else the goal set's local law].
        #[arg(long, value_delimiter = ',', num_args = 1, allow_hyphen_values = true, value_parser = args::finite)]
        u_ref: Vec<f64>,
        /// Add each run's per-step arrays (t in seconds, x, u, status,
        /// margin, set, waypoint) to the JSON, on stdout with --json and in
        /// runs.json with --out (docs/simulate.md, "Trajectories").
        #[arg(long)]
        trajectory: bool,
        /// Send the controller to this goal from step 0 (a fixed point of
        /// `mpc.goals`, or the spec's goal), replacing the scenarios' goal
        /// switches.
        #[arg(long)]
        goal: Option<String>,
        /// Track a reference from a CSV file: one row per step, the states
        /// (and optionally the inputs), comma-separated; past the last row
        /// the last holds (docs/simulate.md, "Goals and references").
        #[arg(long)]
        reference: Option<PathBuf>,
        #[command(flatten)]
        sim: SimArgs,
    },
    /// Every controller (mpcbf, classic, classic-long, cbf) on every
    /// scenario, as one table (Markdown, or JSON with --json).
    Compare {
        /// The spec file.
        spec: PathBuf,
        #[command(flatten)]
        sim: SimArgs,
    },
    /// The region-of-attraction map: which controllers stay safe (and reach
    /// the goal) from a grid of starts over the first two states.
    Roa {
        /// The spec file.
        spec: PathBuf,
        /// Grid points per axis.
        #[arg(long, default_value_t = 21, value_parser = args::grid)]
        grid: usize,
        #[command(flatten)]
        sim: SimArgs,
    },
    /// MPCBF from random safe starts: violations, recursive feasibility,
    /// goal reach and solve-time distribution.
    Montecarlo {
        /// The spec file.
        spec: PathBuf,
        /// Number of random starts.
        #[arg(long, default_value_t = 1000, value_parser = args::runs)]
        runs: usize,
        /// The random seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[command(flatten)]
        sim: SimArgs,
    },
    /// The worst case of one control step: subproblems, interior-point
    /// iterations and flops, to budget the control period on a target.
    Budget {
        /// The spec file.
        spec: PathBuf,
        /// Print the budget as JSON (see docs/runtime.md).
        #[arg(long)]
        json: bool,
        /// The sustained double-precision rate of the target in flop/s,
        /// for the step time the budget implies and its comparison with the
        /// spec's dt [default: 1e9].
        #[arg(long, value_parser = args::positive, conflicts_with = "gflops")]
        flops_per_second: Option<f64>,
        /// The same rate in Gflop/s.
        #[arg(long, value_parser = args::positive)]
        gflops: Option<f64>,
    },
}

/// Options shared by the simulation commands.
#[derive(clap::Args, Clone)]
struct SimArgs {
    /// Control steps per run [default: each scenario's].
    #[arg(long, value_parser = args::steps)]
    steps: Option<usize>,
    /// The goal counts as reached within this distance.
    #[arg(long, default_value_t = 5e-2, value_parser = args::positive)]
    goal_tol: f64,
    /// The horizon of the `classic-long` baseline.
    #[arg(long, default_value_t = 100, value_parser = args::long_horizon)]
    long_horizon: usize,
    /// MPCBF tracks the goal alone, without following the island graph's
    /// routes (docs/routing.md).
    #[arg(long)]
    no_route: bool,
    /// Model mismatch: add a disturbance to every state of the plant each
    /// step, from [-D, D], or with `spec` from the box the spec's
    /// `disturbance` section declares (seeded by --disturbance-seed).
    #[arg(long, default_value = "0", value_parser = args::disturbance)]
    disturbance: args::DisturbanceArg,
    /// How each step's disturbance is drawn from its box.
    #[arg(long, value_enum, default_value_t = DrawArg::Uniform)]
    disturbance_draw: DrawArg,
    /// The plant: the discrete-time model the certificate covers, or the
    /// spec's continuous-time field integrated by RK4 (--substeps per
    /// sample); reports the largest one-step gap between the two.
    #[arg(long, value_enum, default_value_t = PlantArg::Model)]
    plant: PlantArg,
    /// RK4 substeps per sample of the continuous plant.
    #[arg(long, default_value_t = 20, value_parser = args::substeps)]
    substeps: usize,
    /// The seed of the disturbance.
    #[arg(long, default_value_t = 1)]
    disturbance_seed: u64,
    /// Print JSON (see docs/simulate.md) instead of a table.
    #[arg(long)]
    json: bool,
    /// Write the figures (and the table or JSON) into this directory.
    #[arg(long)]
    out: Option<PathBuf>,
    /// The figures' format with --out: SVG, or PNG drawn in pure Rust at
    /// twice the SVG's size with the font the tool ships (no system
    /// fonts or converters needed).
    #[arg(long, value_enum, default_value_t = FormatArg::Svg)]
    format: FormatArg,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum FormatArg {
    /// Scalable vector graphics, text set by the viewer.
    Svg,
    /// Portable network graphics, rasterized by resvg.
    Png,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ControllerArg {
    /// MPCBF, the spec's horizon with terminal sets (eq. 9).
    Mpcbf,
    /// The MPCBF safety filter (eq. 10); same as `mpcbf --mode filter`.
    Filter,
    /// Classic MPC: the spec's horizon, no terminal set.
    Classic,
    /// Classic MPC with a long horizon (--long-horizon).
    ClassicLong,
    /// CBF-only: horizon one with the terminal sets.
    Cbf,
    /// MPCBF without the tube of the spec's declared disturbance (the
    /// nominal controller, safe only for the exact model).
    MpcbfNominal,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum PlantArg {
    /// The exact discrete-time model the certificate covers.
    Model,
    /// The spec's continuous-time field, integrated by RK4.
    Continuous,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum DrawArg {
    /// Uniformly from the box.
    Uniform,
    /// A random vertex of the box: every state at a bound.
    Vertex,
    /// The worst vertex for safety each step: the least safe-set margin
    /// after the step.
    Adversarial,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ModeArg {
    /// Track the goal (eq. 9).
    Controller,
    /// Filter a reference input (eq. 10).
    Filter,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum InvarianceArg {
    /// Invariance of the exact discretized model (what the controller runs).
    Discrete,
    /// The paper's continuous-time condition (Remark 1), for comparison.
    Continuous,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let Some(command) = cli.command else {
        return match cli.spec {
            Some(spec) => generate(
                &spec,
                cli.out,
                cli.runtime,
                cli.force,
                mpcbf_codegen::EmitOptions { c_api: cli.c_api },
            ),
            None => {
                eprintln!(
                    "error: give a spec to generate a controller crate from, or a command; see --help"
                );
                ExitCode::from(2)
            }
        };
    };
    match command {
        Command::Check { spec, json } => match load(&spec) {
            Ok(problem) => {
                if json {
                    match serde_json::to_string_pretty(&problem) {
                        Ok(s) => println!("{s}"),
                        Err(e) => {
                            eprintln!("error: cannot serialize the model: {e}");
                            return ExitCode::from(2);
                        }
                    }
                } else {
                    print!(
                        "{}",
                        report::problem_summary(&problem, &spec.display().to_string())
                    );
                }
                ExitCode::SUCCESS
            }
            Err(e) => fail(e),
        },
        Command::Synth(a) => synth::run(a),
        Command::Simulate {
            spec,
            x0,
            controller,
            mode,
            u_ref,
            trajectory,
            goal,
            reference,
            sim,
        } => done(simulate::simulate(
            &spec,
            &simulate::Request {
                x0: &x0,
                controller,
                mode,
                u_ref: &u_ref,
                trajectory,
                goal: goal.as_deref(),
                reference: reference.as_deref(),
            },
            &sim,
        )),
        Command::Compare { spec, sim } => done(simulate::compare(&spec, &sim)),
        Command::Roa { spec, grid, sim } => done(simulate::roa(&spec, grid, &sim)),
        Command::Montecarlo {
            spec,
            runs,
            seed,
            sim,
        } => done(simulate::montecarlo(&spec, runs, seed, &sim)),
        Command::Budget {
            spec,
            json,
            flops_per_second,
            gflops,
        } => done(budget::run(
            &spec,
            json,
            budget::rate(flops_per_second, gflops),
        )),
    }
}

mod budget;
mod simulate;
mod synth;

/// The exit code of a command that reports its own errors.
fn done(r: Result<(), ExitCode>) -> ExitCode {
    r.err().unwrap_or(ExitCode::SUCCESS)
}

/// Prints a load error; spec errors exit with 1, unreadable files with 2.
fn fail(e: LoadError) -> ExitCode {
    match e {
        LoadError::Precheck(problem, d) => {
            eprint!("{}", report::precheck_context(&problem, &d.file));
            fail(LoadError::Spec(d))
        }
        LoadError::Spec(d) => {
            let text = if std::io::stderr().is_terminal() {
                d.render_color()
            } else {
                d.render_plain()
            };
            eprint!("{text}");
            ExitCode::from(1)
        }
        io @ LoadError::Io(..) => {
            eprintln!("{io}");
            ExitCode::from(2)
        }
    }
}

/// Prints why no verified certificate could be had: synthesis failures as
/// located diagnostics, like `check`'s, anything else as one line. Exit 1.
fn certify_failed(spec: &std::path::Path, e: &mpcbf_codegen::CertifyError) -> ExitCode {
    match e.diagnostics() {
        Some(d) if std::io::stderr().is_terminal() => eprint!("{}", d.render_color()),
        Some(d) => eprint!("{}", d.render_plain()),
        None => eprintln!("error: {}: {e}", spec.display()),
    }
    ExitCode::from(1)
}

/// `mpcbf-gen SPEC [-o DIR]`: writes a standalone controller crate.
fn generate(
    spec: &std::path::Path,
    out: Option<PathBuf>,
    runtime: Option<String>,
    force: bool,
    opts: mpcbf_codegen::EmitOptions,
) -> ExitCode {
    let problem = match load(spec) {
        Ok(p) => p,
        Err(e) => return fail(e),
    };
    let compiled = match compile_announced(spec, problem) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let problem = &compiled.problem;
    let dir = out.unwrap_or_else(|| {
        spec.parent()
            .unwrap_or(std::path::Path::new("."))
            .join(mpcbf_dsl::naming::package_name(&problem.name))
    });
    let runtime = runtime.as_deref().map_or(
        mpcbf_codegen::Runtime::Vendored,
        mpcbf_codegen::Runtime::parse,
    );
    let label = spec
        .file_name()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let json = match mpcbf_codegen::certificate_json(&compiled.certificate) {
        Ok(j) => j,
        Err(e) => {
            eprintln!("error: cannot serialize the certificate: {e}");
            return ExitCode::from(2);
        }
    };
    let files = mpcbf_codegen::crate_files(
        &compiled.lowered,
        &compiled.graph,
        &json,
        &label,
        &runtime,
        &opts,
    );
    let foreign = mpcbf_codegen::foreign_files(&dir, &files);
    if !foreign.is_empty() && !force {
        eprintln!(
            "error: {} holds files that mpcbf-gen did not write, and would overwrite them:",
            dir.display()
        );
        for f in &foreign {
            eprintln!("  {}", f.display());
        }
        eprintln!("help: choose another directory with -o, or pass --force to overwrite them");
        return ExitCode::from(1);
    }
    if let Err(e) = mpcbf_codegen::write_crate(&dir, &files) {
        eprintln!("error: cannot write {}: {e}", dir.display());
        return ExitCode::from(2);
    }
    let how = match compiled.provenance {
        Provenance::Reused { format } => {
            note_old_format(spec, format, false);
            "verified the committed certificate"
        }
        Provenance::Synthesized { .. } => "synthesized and verified",
    };
    println!(
        "{}: {} invariant sets ({how}); wrote {}",
        problem.name,
        compiled.certificate.get().sets.len(),
        dir.display()
    );
    ExitCode::SUCCESS
}

/// Compiles a spec with the certificate beside it for the commands that
/// synthesize only when they must (crate generation and the simulations).
/// When the certificate is missing or stale it says so on stderr before
/// synthesis starts (which can take minutes), shows the fixed points done
/// on a terminal, and ends with the time taken and how to store the new
/// certificate. Failures are printed as `certify_failed` prints them.
/// Shows synthesis as it goes: the fixed points done on the bar, and the
/// news of slow work (the E1004 search's probes) as notes.
fn watch(opts: &mut mpcbf_codegen::SynthOptions, bar: &simulate::Progress) {
    let progress = bar.clone();
    opts.progress = Some(mpcbf_codegen::ProgressHook(std::sync::Arc::new(
        move |done, total| progress.update(done, total),
    )));
    let notes = bar.clone();
    opts.notice = Some(mpcbf_codegen::NoticeHook(std::sync::Arc::new(
        move |line| notes.note(line),
    )));
}

fn compile_announced(
    spec: &std::path::Path,
    problem: mpcbf_dsl::Problem,
) -> Result<mpcbf_codegen::Compiled, ExitCode> {
    let cert_path = mpcbf_codegen::certificate_path(spec);
    // Only a readable certificate with the spec's hash is reused; a file
    // that cannot be read is certify's error to report, not a synthesis.
    let why = match mpcbf_codegen::read_certificate(&cert_path) {
        Ok(c) if c.spec_sha256 == problem.spec_sha256 => None,
        Ok(_) => Some("the certificate beside it was made for another version of the spec"),
        Err(_) if !cert_path.exists() => Some("there is no certificate beside it"),
        Err(_) => None,
    };
    let mut opts = mpcbf_codegen::SynthOptions::default();
    let progress = simulate::Progress::new("synthesizing");
    let start = std::time::Instant::now();
    if let Some(why) = why {
        let n = problem.fixed_points.len();
        eprintln!(
            "note: {}: {why}; synthesizing and verifying {n} invariant set{} …",
            spec.display(),
            if n == 1 { "" } else { "s" }
        );
        watch(&mut opts, &progress);
    }
    let out = mpcbf_codegen::compile(problem, Some(&cert_path), &opts);
    progress.finish();
    match out {
        Ok(compiled) => {
            if let Provenance::Synthesized { replaced_stale } = compiled.provenance {
                eprintln!(
                    "note: synthesized {} sets in {}",
                    compiled.certificate.get().sets.len(),
                    mpcbf_sim::report::seconds(start.elapsed().as_secs_f64())
                );
                note_stale(spec, replaced_stale);
                if !replaced_stale {
                    eprintln!(
                        "note: `mpcbf-gen synth {} --write` stores the certificate, so the next run only verifies it",
                        spec.display()
                    );
                }
            }
            Ok(compiled)
        }
        Err(e) => Err(certify_failed(spec, &e)),
    }
}

/// Says when the certificate beside the spec was made for another version
/// of it, so a new one was synthesized (and not written).
fn note_stale(spec: &std::path::Path, replaced_stale: bool) {
    if replaced_stale {
        eprintln!(
            "note: {} was made for another version of the spec; synthesized a new one \
             (`mpcbf-gen synth {} --write` stores it)",
            mpcbf_codegen::certificate_path(spec).display(),
            spec.display()
        );
    }
}

/// Says when a certificate was read in an older layout, and how to update
/// it (unless it is being rewritten right now).
fn note_old_format(spec: &std::path::Path, format: u32, rewriting: bool) {
    let current = mpcbf_codegen::CERTIFICATE_FORMAT;
    if format < current && !rewriting {
        eprintln!(
            "note: {} is in certificate format {format}; it verified, and its unchecked fields were ignored. \
             `mpcbf-gen synth {} --write` rewrites it in format {current}",
            mpcbf_codegen::certificate_path(spec).display(),
            spec.display()
        );
    }
}

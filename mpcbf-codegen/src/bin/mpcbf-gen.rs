//! `mpcbf-gen`: the command-line front door of the MPCBF compiler.
//! It only parses arguments and prints; the work is in `mpcbf_codegen`.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use mpcbf_codegen::{LoadError, load, report};

/// Compile `.mpcbf` specs into guaranteed-safe MPC controllers.
#[derive(Parser)]
#[command(name = "mpcbf-gen", version, about = "Compile .mpcbf specs into guaranteed-safe MPC controllers (MPCBF).", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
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
    Synth {
        /// The spec file.
        spec: PathBuf,
        /// Print the verified certificate as JSON (see docs/certificate.md).
        #[arg(long)]
        json: bool,
        /// The invariance condition to impose; verification always checks
        /// the discretized model.
        #[arg(long, value_enum, default_value_t = InvarianceArg::Discrete)]
        invariance: InvarianceArg,
        /// Stop after the baseline SDP (obstacles as halfspaces), for comparison.
        #[arg(long)]
        baseline: bool,
        /// Write the certificate beside the spec (SPEC with `.cert.json`).
        #[arg(long)]
        write: bool,
        /// Synthesize even if a matching certificate exists beside the spec.
        #[arg(long)]
        fresh: bool,
    },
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
    match cli.command {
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
        Command::Synth {
            spec,
            json,
            invariance,
            baseline,
            write,
            fresh,
        } => {
            let problem = match load(&spec) {
                Ok(p) => p,
                Err(e) => return fail(e),
            };
            let opts = mpcbf_codegen::synth::Options {
                invariance: match invariance {
                    InvarianceArg::Discrete => mpcbf_codegen::certificate::Invariance::Discrete,
                    InvarianceArg::Continuous => mpcbf_codegen::certificate::Invariance::Continuous,
                },
                baseline_only: baseline,
                ..Default::default()
            };
            let cert_path = mpcbf_codegen::certificate::path_for(&spec);
            let reuse = (!fresh && !baseline).then_some(cert_path.as_path());
            match mpcbf_codegen::certify(&problem, reuse, &opts) {
                Ok((cert, provenance, reports)) => {
                    if write {
                        match mpcbf_codegen::certificate::write(&cert_path, &cert) {
                            Ok(changed) => eprintln!(
                                "{} {}",
                                if changed { "wrote" } else { "unchanged:" },
                                cert_path.display()
                            ),
                            Err(e) => {
                                eprintln!("error: cannot write {}: {e}", cert_path.display());
                                return ExitCode::from(2);
                            }
                        }
                    }
                    if provenance == mpcbf_codegen::Provenance::Reused {
                        eprintln!(
                            "verified the existing certificate {} (spec unchanged)",
                            cert_path.display()
                        );
                    }
                    if json {
                        match serde_json::to_string_pretty(cert.get()) {
                            Ok(s) => println!("{s}"),
                            Err(e) => {
                                eprintln!("error: cannot serialize the certificate: {e}");
                                return ExitCode::from(2);
                            }
                        }
                    } else {
                        print!(
                            "{}",
                            report::certificate_summary(&problem, cert.get(), &reports)
                        );
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: synthesis failed for {}: {e}", spec.display());
                    ExitCode::from(1)
                }
            }
        }
    }
}

/// Prints a load error; spec errors exit with 1, unreadable files with 2.
fn fail(e: LoadError) -> ExitCode {
    match e {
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

//! `mpcbf-gen synth`: synthesize (or reuse) and verify the certificate,
//! optionally write it beside the spec, and print it or its summary.

use std::path::PathBuf;
use std::process::ExitCode;

use mpcbf_codegen::{Provenance, load};
use mpcbf_sim::report;

use super::{InvarianceArg, certify_failed, fail, note_old_format, note_stale, simulate, watch};

/// The arguments of `synth`.
#[derive(clap::Args)]
pub(crate) struct SynthArgs {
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
    /// Polynomial dynamics: the degree of the feedback `Y(δ)` (0 is a
    /// linear local law; 1 adds quadratic terms). A certificate beside
    /// the spec is reused whatever degree it was made with; pass
    /// `--fresh` to synthesize with this one.
    #[arg(long, default_value_t = 0, value_name = "D")]
    feedback_degree: u32,
    /// The most seconds the search for the largest disturbance a failed
    /// robust point passes (E1004) takes per point; each probe is a
    /// robust synthesis of its own, reported as it finishes.
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    search_seconds: f64,
}

/// Runs `synth`.
pub(crate) fn run(a: SynthArgs) -> ExitCode {
    let SynthArgs {
        spec,
        json,
        invariance,
        baseline,
        write,
        fresh,
        feedback_degree,
        search_seconds,
    } = a;
    let problem = match load(&spec) {
        Ok(p) => p,
        Err(e) => return fail(e),
    };
    let Ok(search_limit) = std::time::Duration::try_from_secs_f64(search_seconds) else {
        eprintln!("error: --search-seconds must be a number of seconds ≥ 0, got {search_seconds}");
        return ExitCode::from(2);
    };
    let bar = simulate::Progress::new("synthesizing");
    let mut opts = mpcbf_codegen::SynthOptions {
        invariance: match invariance {
            InvarianceArg::Discrete => mpcbf_codegen::Invariance::Discrete,
            InvarianceArg::Continuous => mpcbf_codegen::Invariance::Continuous,
        },
        baseline_only: baseline,
        feedback_degree,
        search_limit,
        ..Default::default()
    };
    watch(&mut opts, &bar);
    let cert_path = mpcbf_codegen::certificate_path(&spec);
    let reuse = (!fresh && !baseline).then_some(cert_path.as_path());
    let out = mpcbf_codegen::compile(problem, reuse, &opts);
    bar.finish();
    match out {
        Ok(mut compiled) => {
            // Writing an existing certificate adds the contraction
            // claims an older one lacks; its sets stay as they are.
            if write && matches!(compiled.provenance, Provenance::Reused { .. }) {
                match mpcbf_codegen::add_contraction_claims(
                    &compiled.problem,
                    compiled.certificate.clone(),
                ) {
                    Ok(c) => compiled.certificate = c,
                    Err(listed) => {
                        eprintln!(
                            "error: the contraction claims added to {} do not verify:\n{listed}",
                            cert_path.display(),
                        );
                        return ExitCode::from(2);
                    }
                }
            }
            let cert = &compiled.certificate;
            if write {
                match mpcbf_codegen::write_certificate(&cert_path, cert) {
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
            match compiled.provenance {
                Provenance::Reused { format } => {
                    eprintln!(
                        "verified the existing certificate {} (spec unchanged)",
                        cert_path.display()
                    );
                    note_old_format(&spec, format, write);
                }
                Provenance::Synthesized { replaced_stale } if !write => {
                    note_stale(&spec, replaced_stale)
                }
                Provenance::Synthesized { .. } => {}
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
                print!("{}", report::certificate_summary(&compiled));
            }
            ExitCode::SUCCESS
        }
        Err(e) => certify_failed(&spec, &e),
    }
}

//! Every committed certificate is what a fresh synthesis of its spec
//! writes, byte for byte (docs/certificate.md, "The same bytes on every
//! machine"): what `mpcbf-gen synth --fresh --write SPEC` does, run here
//! through the same library calls.
//!
//! So a reviewer sees only the islands a spec change really moves, and a
//! change to the numerics that moves any certificate fails here until the
//! certificates are regenerated and reviewed with it. The bytes are the
//! same on every x86_64 CPU because nothing in the synthesis path picks a
//! floating-point kernel by CPU; `mpcbf-codegen/tests/same_bits.rs` holds
//! that part.
//!
//! One test per spec, so the harness spreads them over the cores; the
//! eight-link chains take about 20 s each in release.

use std::path::{Path, PathBuf};

use mpcbf_codegen::certify::synth::Options;
use mpcbf_tests::{relative, root};

/// The options each committed certificate was made with, where they are
/// not the defaults (the certificate does not record them).
fn options_for(spec: &str) -> Options {
    match spec {
        // The README's polynomial local law: `--feedback-degree 1`.
        "specs/van_der_pol.mpcbf" => Options {
            feedback_degree: 1,
            ..Options::default()
        },
        _ => Options::default(),
    }
}

/// Synthesizes `spec` afresh and compares the certificate file's bytes
/// with the committed one's.
fn resynthesize(spec: &str) {
    let path = root().join(spec);
    let problem = mpcbf_codegen::load(&path).unwrap_or_else(|e| panic!("{spec}: {e}"));
    let compiled = mpcbf_codegen::compile(problem, None, &options_for(spec))
        .unwrap_or_else(|e| panic!("{spec} does not synthesize: {e:?}"));
    let fresh = mpcbf_codegen::certify::certificate::to_json(&compiled.certificate).unwrap();
    let cert_path = mpcbf_codegen::certify::certificate::path_for(&path);
    let committed = std::fs::read_to_string(&cert_path).unwrap();
    if fresh != committed {
        let (line, (want, got)) = committed
            .lines()
            .zip(fresh.lines())
            .enumerate()
            .find(|(_, (a, b))| a != b)
            .unwrap_or((
                committed.lines().count().min(fresh.lines().count()),
                ("", ""),
            ));
        panic!(
            "a fresh synthesis of {spec} differs from {}: first at line {}\n  committed: {want}\n  fresh:     {got}\n\
             Regenerate with `mpcbf-gen synth --fresh --write {spec}` (with the options in \
             tests/tests/resynthesis.rs) and review the change.",
            relative(&cert_path),
            line + 1
        );
    }
}

/// One `#[test]` per committed certificate, and the list they cover.
macro_rules! committed {
    ($($name:ident => $spec:literal,)*) => {
        $(
            #[test]
            fn $name() {
                resynthesize($spec);
            }
        )*
        const COVERED: &[&str] = &[$($spec),*];
    };
}

committed! {
    double_integrator => "specs/double_integrator.mpcbf",
    double_integrator_auto => "specs/double_integrator_auto.mpcbf",
    double_integrator_robust => "specs/double_integrator_robust.mpcbf",
    linear2d => "specs/linear2d.mpcbf",
    linear2d_robust => "specs/linear2d_robust.mpcbf",
    maze => "specs/maze.mpcbf",
    quadrotor => "specs/quadrotor.mpcbf",
    rigid_body => "specs/rigid_body.mpcbf",
    superellipse => "specs/superellipse.mpcbf",
    van_der_pol => "specs/van_der_pol.mpcbf",
    van_der_pol_continuous => "specs/van_der_pol_continuous.mpcbf",
    van_der_pol_robust => "specs/van_der_pol_robust.mpcbf",
    point_mass_drag => "tests/routing/point_mass_drag.mpcbf",
    double_integrator_goals => "tests/goals/double_integrator_goals.mpcbf",
    linear2d_circle => "tests/goals/linear2d_circle.mpcbf",
    maze_goals => "tests/goals/maze_goals.mpcbf",
    chain1_n10 => "tests/scaling/chain1_n10.mpcbf",
    chain1_n20 => "tests/scaling/chain1_n20.mpcbf",
    chain1_n40 => "tests/scaling/chain1_n40.mpcbf",
    chain2_n10 => "tests/scaling/chain2_n10.mpcbf",
    chain2_n20 => "tests/scaling/chain2_n20.mpcbf",
    chain2_n40 => "tests/scaling/chain2_n40.mpcbf",
    chain4_n10 => "tests/scaling/chain4_n10.mpcbf",
    chain4_n20 => "tests/scaling/chain4_n20.mpcbf",
    chain4_n40 => "tests/scaling/chain4_n40.mpcbf",
    chain6_n10 => "tests/scaling/chain6_n10.mpcbf",
    chain6_n20 => "tests/scaling/chain6_n20.mpcbf",
    chain6_n40 => "tests/scaling/chain6_n40.mpcbf",
    chain8_n10 => "tests/scaling/chain8_n10.mpcbf",
    chain8_n20 => "tests/scaling/chain8_n20.mpcbf",
    chain8_n40 => "tests/scaling/chain8_n40.mpcbf",
}

/// Every `.cert.json` beside a spec under `dir`, as a path from the root.
fn committed_beside_specs(dir: &Path, out: &mut Vec<String>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path: PathBuf = entry.unwrap().path();
        if path.is_dir() {
            committed_beside_specs(&path, out);
        } else if path.extension().is_some_and(|e| e == "mpcbf")
            && mpcbf_codegen::certify::certificate::path_for(&path).exists()
        {
            out.push(relative(&path));
        }
    }
}

#[test]
fn every_committed_certificate_is_covered() {
    let mut found = Vec::new();
    for dir in ["specs", "tests"] {
        committed_beside_specs(&root().join(dir), &mut found);
    }
    found.sort();
    let mut covered: Vec<String> = COVERED.iter().map(|s| s.to_string()).collect();
    covered.sort();
    assert_eq!(
        found, covered,
        "every spec with a committed certificate needs a line in tests/tests/resynthesis.rs"
    );
}

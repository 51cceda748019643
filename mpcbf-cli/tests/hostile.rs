//! Every subcommand with hostile arguments (NaN, infinities, zero,
//! negative and huge numbers, wrong arity, missing or wrong files) ends with
//! a clean error and a non-zero exit status, never a panic and never a run
//! that reports success.

mod common;
use common::root;

use std::process::Command;

/// Runs `mpcbf-gen` and checks it failed cleanly: a non-zero exit, a
/// message on stderr, and no panic.
fn refused(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_mpcbf-gen"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("mpcbf-gen runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "{args:?} succeeded:\n{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(
        out.status.code().is_some_and(|c| c == 1 || c == 2),
        "{args:?}: exit {:?}\n{err}",
        out.status
    );
    assert!(!err.trim().is_empty(), "{args:?}: no message");
    assert!(
        !err.contains("panicked") && !err.contains("RUST_BACKTRACE"),
        "{args:?} panicked:\n{err}"
    );
}

const SPEC: &str = "specs/linear2d.mpcbf";

#[test]
fn non_finite_states_references_and_disturbances_are_refused() {
    for x0 in ["NaN,0", "0,inf", "-inf,0", "1e400,0", "0,nan"] {
        refused(&["simulate", SPEC, "--x0", x0]);
    }
    refused(&[
        "simulate",
        SPEC,
        "--x0",
        "0.1,0.1",
        "--controller",
        "filter",
        "--u-ref",
        "NaN",
    ]);
    for d in ["NaN", "inf", "-1", "-1e-9"] {
        refused(&["simulate", SPEC, "--disturbance", d]);
        refused(&["montecarlo", SPEC, "--runs", "2", "--disturbance", d]);
    }
    for t in ["0", "-0.1", "NaN", "inf"] {
        refused(&["compare", SPEC, "--goal-tol", t]);
    }
}

#[test]
fn zero_negative_and_huge_counts_are_refused() {
    for steps in ["0", "-1", "1000001", "99999999999999999999", "1.5"] {
        refused(&["simulate", SPEC, "--steps", steps]);
    }
    for h in ["0", "-3", "2001", "18446744073709551616"] {
        refused(&["compare", SPEC, "--long-horizon", h]);
    }
    for g in ["0", "1", "202", "-21"] {
        refused(&["roa", SPEC, "--grid", g]);
    }
    for r in ["0", "-5", "1000001"] {
        refused(&["montecarlo", SPEC, "--runs", r]);
    }
    for seed in ["-1", "1e3", "x"] {
        refused(&["montecarlo", SPEC, "--runs", "1", "--seed", seed]);
        refused(&["simulate", SPEC, "--disturbance-seed", seed]);
    }
}

#[test]
fn wrong_arity_and_unknown_arguments_are_refused() {
    refused(&["simulate", SPEC, "--x0", "0.1"]);
    refused(&["simulate", SPEC, "--x0", "0.1,0.2,0.3"]);
    refused(&["simulate", SPEC, "--x0"]);
    refused(&[
        "simulate",
        SPEC,
        "--controller",
        "filter",
        "--u-ref",
        "0.1,0.2",
    ]);
    refused(&["simulate", SPEC, "--controller", "nonsense"]);
    refused(&["check", SPEC, "--bogus"]);
    refused(&["roa", SPEC, "--grid"]);
    refused(&["synth", SPEC, "--invariance", "sideways"]);
    refused(&[]);
}

#[test]
fn missing_and_wrong_files_are_refused() {
    for cmd in [
        vec!["check", "specs/nope.mpcbf"],
        vec!["synth", "specs/nope.mpcbf"],
        vec!["simulate", "specs/nope.mpcbf"],
        vec!["compare", "specs/nope.mpcbf"],
        vec!["roa", "specs/nope.mpcbf"],
        vec!["montecarlo", "specs/nope.mpcbf"],
        vec!["specs/nope.mpcbf"],
        vec!["check", "specs"],
        vec!["check", "specs/linear2d.cert.json"],
        // A device never ends: at most the size limit is read.
        vec!["check", "/dev/zero"],
        vec!["check", "/dev/urandom"],
    ] {
        refused(&cmd);
    }
}

/// A UTF-8 byte-order mark, which some editors write, is accepted.
#[test]
fn a_byte_order_mark_is_accepted() {
    let dir = std::env::temp_dir().join(format!("mpcbf-bom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("plant.mpcbf");
    let mut bytes = b"\xef\xbb\xbf".to_vec();
    bytes.extend(std::fs::read(root().join(SPEC)).unwrap());
    std::fs::write(&spec, bytes).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mpcbf-gen"))
        .args(["check", &spec.to_string_lossy()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `-o DIR` never overwrites a file that mpcbf-gen did not write, unless
/// `--force` says so; its own files it rewrites freely.
#[test]
fn output_refuses_to_overwrite_foreign_files() {
    let dir = std::env::temp_dir().join(format!("mpcbf-foreign-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("src")).unwrap();
    let mine = "[package]\nname = \"mine\"\nversion = \"1.0.0\"\n";
    std::fs::write(dir.join("Cargo.toml"), mine).unwrap();
    std::fs::write(dir.join("certificate.json"), "{\"notes\": true}\n").unwrap();
    let run = |extra: &[&str]| {
        let d = dir.to_string_lossy().to_string();
        let mut args = vec![SPEC, "-o", d.as_str(), "--runtime", "../rt"];
        args.extend_from_slice(extra);
        Command::new(env!("CARGO_BIN_EXE_mpcbf-gen"))
            .args(&args)
            .current_dir(root())
            .output()
            .unwrap()
    };
    let out = run(&[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("Cargo.toml") && err.contains("certificate.json"),
        "{err}"
    );
    assert!(err.contains("--force"), "{err}");
    assert_eq!(
        std::fs::read_to_string(dir.join("Cargo.toml")).unwrap(),
        mine
    );
    assert!(
        !dir.join("src/lib.rs").exists(),
        "nothing is written when refused"
    );

    let out = run(&["--force"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cargo = std::fs::read_to_string(dir.join("Cargo.toml")).unwrap();
    assert!(cargo.starts_with("# @generated by mpcbf-gen"), "{cargo}");
    // Its own files it rewrites without being asked.
    let out = run(&[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

//! The generated controller's step path cannot panic, shown by a link:
//! `tests/panic-check` puts controller and filter steps (a state of
//! run-time length, a reset, the firmware example's fixed-size path, and
//! the controller's construction) into a `no_std`, `no_main` binary whose
//! panic handler calls a symbol defined nowhere. The release build with LTO
//! links only if the optimizer removed every panic path (docs/runtime.md).
//! The canary (`src/bin/canary.rs`, one control step and one
//! out-of-bounds index, in the same profile) must fail, so a link that
//! succeeds means something.
//!
//! The same package holds the zero-allocation check of the generated
//! steps, so both build as firmware does: without the runtime's `lab`
//! feature, which this workspace's lab crates turn on.

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs `tests/panic-check/run.sh` with `args`, in a target directory of
/// its own under the workspace's.
fn run(args: &[&str]) -> Output {
    let root = mpcbf_tests::root();
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target"))
        .join("panic-check");
    Command::new("bash")
        .arg(root.join("tests/panic-check/run.sh"))
        .args(args)
        .env("CARGO_TARGET_DIR", target)
        .output()
        .expect("bash runs")
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

#[test]
fn the_step_path_links_without_a_panic_handler() {
    let out = run(&[]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out));
    assert!(
        text(&out).contains("no panic is reachable"),
        "{}",
        text(&out)
    );
    // The canary shares the dependencies' build, so it runs in the same
    // test: one deliberate out-of-bounds index must make the link fail and
    // be reported as a bounds check.
    let canary = run(&["--canary"]);
    assert_eq!(canary.status.code(), Some(1), "{}", text(&canary));
    assert!(
        text(&canary).contains("panic_bounds_check"),
        "{}",
        text(&canary)
    );
}

#[test]
fn the_generated_steps_do_not_allocate() {
    let root = mpcbf_tests::root();
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target"))
        .join("panic-check");
    let out = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(["run", "--release", "--quiet", "--bin", "alloc_check"])
        .current_dir(root.join("tests/panic-check"))
        .env("CARGO_TARGET_DIR", target)
        .output()
        .expect("cargo runs");
    assert_eq!(out.status.code(), Some(0), "{}", text(&out));
    assert!(text(&out).contains("made no allocation"), "{}", text(&out));
}

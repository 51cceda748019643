//! The `mpcbf-gen` binary as a user runs it.

use std::process::Command;

fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn mpcbf_gen(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mpcbf-gen"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("mpcbf-gen runs")
}

#[test]
fn check_prints_a_summary() {
    let out = mpcbf_gen(&["check", "specs/linear2d.mpcbf"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    insta::assert_snapshot!(String::from_utf8(out.stdout).unwrap());
}

#[test]
fn check_json_is_the_model() {
    let out = mpcbf_gen(&["check", "specs/linear2d.mpcbf", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["format_version"], 1);
    assert_eq!(v["fixed_points"].as_array().unwrap().len(), 3);
}

#[test]
fn check_rejects_a_bad_spec_with_exit_code_1() {
    let out = mpcbf_gen(&["check", "tests/bad/a_not_square.mpcbf"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("E0201") && err.contains("tests/bad/a_not_square.mpcbf:"),
        "{err}"
    );
}

#[test]
fn check_reports_a_missing_file_with_exit_code_2() {
    let out = mpcbf_gen(&["check", "specs/does-not-exist.mpcbf"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn help_is_stable() {
    let out = mpcbf_gen(&["--help"]);
    assert!(out.status.success());
    insta::assert_snapshot!(String::from_utf8(out.stdout).unwrap());
}

//! The build-time compiler is what firmware build scripts depend on, so its
//! dependency tree must not carry the command line, plotting, progress bars
//! or the simulation lab: those live in `mpcbf-cli` and `mpcbf-sim`.

use std::process::Command;

/// Packages that belong to the front doors and the lab, never to the
/// compiler's normal or build dependencies.
const FORBIDDEN: [&str; 8] = [
    "clap",
    "indicatif",
    "pathdiff",
    "plotters",
    "rand",
    "rayon",
    "mpcbf-sim",
    "mpcbf-cli",
];

#[test]
fn the_compiler_has_no_cli_or_lab_dependencies() {
    let out = Command::new(env!("CARGO"))
        .args([
            "tree",
            "-p",
            "mpcbf-codegen",
            "-e",
            "normal,build",
            "--prefix",
            "none",
            "--format",
            "{p}",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo runs");
    let tree = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && tree.contains("mpcbf-codegen") && tree.contains("clarabel"),
        "cargo tree failed or printed an unexpected tree:\n{tree}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let names: Vec<&str> = tree
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    for bad in FORBIDDEN {
        assert!(
            !names.contains(&bad),
            "mpcbf-codegen depends on `{bad}`:\n{tree}"
        );
    }
}

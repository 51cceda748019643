//! The build-time compiler is what firmware build scripts depend on, so its
//! dependency tree must not carry the command line, plotting, progress bars
//! or the simulation lab: those live in `mpcbf-cli` and `mpcbf-sim`.

mod common;
use common::cargo_tree;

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
    let names = cargo_tree::packages(&["-p", "mpcbf-codegen", "-e", "normal,build"]);
    for bad in FORBIDDEN {
        assert!(
            !names.iter().any(|n| n == bad),
            "mpcbf-codegen depends on `{bad}`:\n{}",
            names.join("\n")
        );
    }
}

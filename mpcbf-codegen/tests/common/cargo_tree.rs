//! The package names of a `cargo tree` of this workspace, for the tests
//! that hold the compiler's dependency graph to what it may contain.

use std::process::Command;

/// The packages `cargo tree ARGS` lists (with repeats), checked to be a
/// real tree: one that has the compiler and its SDP solver in it.
pub fn packages(args: &[&str]) -> Vec<String> {
    let out = Command::new(env!("CARGO"))
        .arg("tree")
        .args(args)
        .args(["--prefix", "none", "--format", "{p}"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("mpcbf-codegen") && text.contains("clarabel"),
        "`cargo tree {}` failed or printed an unexpected tree:\n{text}\n{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    text.lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect()
}

//! Generates every spec's controller into OUT_DIR with the build.rs API, so
//! the generated code is compiled (under `deny(warnings)`) by every test run.

use std::path::Path;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ is in the workspace")
        .to_path_buf();
    let mut dirs = vec![root.join("specs")];
    // The scaling benchmark's chains, only with its feature (fifteen more
    // controllers would slow every test build).
    if std::env::var_os("CARGO_FEATURE_SCALING").is_some() {
        dirs.push(root.join("tests/scaling"));
    }
    let mut names = Vec::new();
    for dir in &dirs {
        println!("cargo:rerun-if-changed={}", dir.display());
        names.extend(
            std::fs::read_dir(dir)
                .expect("the spec directory exists")
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "mpcbf")),
        );
    }
    // The fixture whose controller has several goals (docs/routing.md,
    // "Goals at run time"): its generated code is compiled and compared
    // with the interpreted model in tests/tests/goals.rs.
    let goals = root.join("tests/goals/double_integrator_goals.mpcbf");
    println!("cargo:rerun-if-changed={}", goals.display());
    names.push(goals);
    names.sort();
    let mut b = mpcbf_codegen::Builder::new();
    b.synthesis(mpcbf_codegen::Synthesis::Never);
    // The C API too, so its `extern "C"` functions compile under the same
    // lints and the C-ABI tests and bench can call them.
    b.c_api(true);
    for spec in &names {
        b.spec(spec);
    }
    b.compile().unwrap_or_else(|e| e.exit());
}

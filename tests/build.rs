//! Generates every spec's controller into OUT_DIR with the build.rs API, so
//! the generated code is compiled (under `deny(warnings)`) by every test run.

use std::path::Path;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ is in the workspace")
        .to_path_buf();
    let specs = root.join("specs");
    println!("cargo:rerun-if-changed={}", specs.display());
    let mut names: Vec<_> = std::fs::read_dir(&specs)
        .expect("specs/ exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mpcbf"))
        .collect();
    names.sort();
    let mut b = mpcbf_codegen::Builder::new();
    b.synthesis(mpcbf_codegen::Synthesis::Never);
    for spec in &names {
        b.spec(spec);
    }
    b.compile().unwrap_or_else(|e| e.exit());
}

//! Generates the committed specs (`specs/*.mpcbf`) with their C API, from
//! their committed certificates, and lists the modules for `lib.rs`.
//! `MPCBF_FOOTPRINT_SPECS` (names separated by commas) picks some of them;
//! unset, every committed spec is built.

use std::fmt::Write as _;
use std::path::Path;

fn main() {
    let specs = Path::new("../../specs");
    let mut names: Vec<String> = std::fs::read_dir(specs)
        .expect("specs/ is readable")
        .filter_map(|e| {
            let path = e.ok()?.path();
            let stem = path.file_name()?.to_str()?.strip_suffix(".mpcbf")?;
            Some(stem.to_owned())
        })
        .collect();
    names.sort();
    println!("cargo::rerun-if-env-changed=MPCBF_FOOTPRINT_SPECS");
    if let Ok(picked) = std::env::var("MPCBF_FOOTPRINT_SPECS") {
        let picked: Vec<&str> = picked.split(',').map(str::trim).collect();
        for name in &picked {
            assert!(names.iter().any(|n| n == name), "no committed spec `{name}`");
        }
        names.retain(|n| picked.contains(&n.as_str()));
    }
    let mut builder = mpcbf_codegen::Builder::new();
    builder.synthesis(mpcbf_codegen::Synthesis::Never).c_api(true);
    let mut modules = String::new();
    for name in &names {
        builder.spec(specs.join(format!("{name}.mpcbf")));
        writeln!(modules, "pub mod {name} {{ mpcbf_runtime::include_controller!(\"{name}\"); }}").unwrap();
    }
    builder.compile().unwrap_or_else(|e| e.exit());
    let out = std::env::var("OUT_DIR").expect("cargo sets OUT_DIR");
    std::fs::write(Path::new(&out).join("specs.rs"), modules).expect("OUT_DIR is writable");
    println!("cargo::rerun-if-changed=../../specs");
}

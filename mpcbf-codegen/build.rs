//! Embeds the runtime's sources, which a generated crate can carry as its
//! own copy of `mpcbf-runtime` (`emit::krate::Runtime::Vendored`), and fails
//! early, with the package to install, when the SDP solver's system
//! BLAS/LAPACK is missing, instead of leaving the user a linker error.

use std::path::{Path, PathBuf};

/// Every `.rs` file under `dir`, sorted, so the table is deterministic.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    for p in paths {
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// `OUT_DIR/runtime_sources.rs`: `(path under src/, contents)` of every
/// source file of the runtime beside this crate, included at compile time.
fn embed_runtime() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_default());
    let src = manifest.join("../mpcbf-runtime/src");
    println!("cargo:rerun-if-changed={}", src.display());
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut table = String::from("&[\n");
    for f in &files {
        println!("cargo:rerun-if-changed={}", f.display());
        let rel = f
            .strip_prefix(&src)
            .unwrap_or(f)
            .to_string_lossy()
            .replace('\\', "/");
        let abs = f.canonicalize().unwrap_or_else(|_| f.clone());
        table.push_str(&format!(
            "    ({rel:?}, include_str!({:?})),\n",
            abs.display().to_string()
        ));
    }
    table.push_str("]\n");
    let out =
        PathBuf::from(std::env::var("OUT_DIR").unwrap_or_default()).join("runtime_sources.rs");
    if std::fs::read_to_string(&out).ok().as_deref() != Some(table.as_str()) {
        let _ = std::fs::write(&out, table);
    }
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    embed_runtime();
    // Only the opt-in `openblas` feature links a system library; the
    // default solver's BLAS/LAPACK is mpcbf-lapack, in pure Rust.
    if std::env::var_os("CARGO_FEATURE_OPENBLAS").is_none() {
        return;
    }
    let dirs = [
        "/usr/lib/x86_64-linux-gnu",
        "/usr/lib/aarch64-linux-gnu",
        "/usr/lib64",
        "/usr/lib",
        "/usr/local/lib",
        "/opt/homebrew/opt/openblas/lib",
        "/usr/local/opt/openblas/lib",
    ];
    let names = ["libopenblas.so", "libopenblas.dylib", "libopenblas.a"];
    let mut extra: Vec<String> = std::env::var("OPENBLAS_LIB_DIR").into_iter().collect();
    extra.extend(
        std::env::var("LIBRARY_PATH")
            .unwrap_or_default()
            .split(':')
            .filter(|s| !s.is_empty())
            .map(String::from),
    );
    let found = extra.iter().map(String::as_str).chain(dirs).any(|d| {
        names
            .iter()
            .any(|n| std::path::Path::new(d).join(n).exists())
    });
    if !found {
        eprintln!(
            "\nerror: mpcbf-codegen's `openblas` feature links the system's OpenBLAS, and libopenblas was not found.\n\
             \n    Debian/Ubuntu:  sudo apt-get install libopenblas-dev\n    Fedora:         sudo dnf install openblas-devel\n    macOS:          brew install openblas\n\
             \nOr build without the feature: the default provider, mpcbf-lapack, is pure Rust.\n\
             If OpenBLAS is installed elsewhere, set OPENBLAS_LIB_DIR.\n"
        );
        std::process::exit(1);
    }
}

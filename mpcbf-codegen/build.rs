//! Fails early, with the package to install, when the SDP solver's system
//! BLAS/LAPACK is missing, instead of leaving the user a linker error.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_SOLVER").is_none() {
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
            "\nerror: mpcbf-codegen's SDP solver (Clarabel) needs a system BLAS/LAPACK, and libopenblas was not found.\n\
             \n    Debian/Ubuntu:  sudo apt-get install libopenblas-dev\n    Fedora:         sudo dnf install openblas-devel\n    macOS:          brew install openblas\n\
             \nOr build without synthesis (committed certificates only): --no-default-features.\n\
             If OpenBLAS is installed elsewhere, set OPENBLAS_LIB_DIR.\n"
        );
        std::process::exit(1);
    }
}

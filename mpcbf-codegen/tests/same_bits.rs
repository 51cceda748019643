//! Synthesis gives the same bits on every x86_64 CPU (docs/certificate.md,
//! "The same bytes on every machine"), because nothing on its path
//! chooses how to compute a float by the CPU it runs on:
//!
//! - no linear-algebra crate that dispatches SIMD kernels at run time
//!   (faer through pulp and gemm, nalgebra's `std` products through
//!   matrixmultiply): an FMA kernel rounds `a·b + c` once, a plain one
//!   twice, and a wider kernel sums in another order;
//! - no call to the platform's math library for `exp`, `ln`, `sin`, `cos`,
//!   `tan` or `pow`: glibc picks FMA or non-FMA versions of these by CPU.
//!   The synthesis path calls the pure-Rust `libm` instead.
//!
//! What remains is IEEE-754 arithmetic and `√`, which are correctly
//! rounded everywhere, in an order the compiler keeps (Rust neither fuses
//! nor reassociates float operations). `tests/tests/resynthesis.rs` holds
//! the committed certificates to a fresh synthesis's bytes.

use std::path::Path;

mod common;
use common::cargo_tree;

/// Crates that pick a floating-point kernel by the CPU at run time. (sha2's
/// `cpufeatures` also dispatches, but a hash is exact integer work.)
const CPU_DISPATCHED: [&str; 8] = [
    "faer",
    "pulp",
    "gemm",
    "gemm-f64",
    "nano-gemm",
    "nano-gemm-f64",
    "private-gemm-x86",
    "matrixmultiply",
];

#[test]
fn no_float_kernel_is_chosen_by_the_cpu() {
    // What a firmware build script gets, and what the workspace's own
    // builds (the CLI that writes committed certificates, the tests) get
    // with every feature they unify.
    for args in [
        &["-p", "mpcbf-codegen", "-e", "normal,build"][..],
        &["--workspace", "-e", "normal,build,dev"][..],
    ] {
        let names = cargo_tree::packages(args);
        for bad in CPU_DISPATCHED {
            assert!(
                !names.iter().any(|n| n == bad),
                "`cargo tree {}` has `{bad}`, which picks its float kernels by CPU",
                args.join(" ")
            );
        }
    }
}

/// Methods of `f64` that call the platform's math library, caught as
/// `x.name(` and as `f64::name(`.
const PLATFORM_MATH: [&str; 21] = [
    "exp", "exp2", "exp_m1", "ln", "ln_1p", "log", "log2", "log10", "powf", "sin", "cos", "tan",
    "sin_cos", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "hypot",
];

/// The lines of `path` before its first `#[cfg(test)]` (tests sit at the
/// ends of files here), without `//` comments.
fn code_lines(path: &Path) -> Vec<(usize, String)> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .enumerate()
        .take_while(|(_, l)| !l.trim_start().starts_with("#[cfg(test)]"))
        .map(|(i, l)| (i + 1, l.split("//").next().unwrap_or("").to_string()))
        .collect()
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn the_synthesis_path_calls_no_platform_math() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut files = Vec::new();
    for krate in ["mpcbf-dsl", "mpcbf-codegen", "mpcbf-lapack"] {
        rust_files(&root.join(krate).join("src"), &mut files);
    }
    files.sort();
    assert!(files.len() > 40, "found only {} sources", files.len());
    let mut found = Vec::new();
    for f in &files {
        for (line, code) in code_lines(f) {
            for m in PLATFORM_MATH {
                if code.contains(&format!(".{m}(")) || code.contains(&format!("f64::{m}(")) {
                    found.push(format!("{}:{line}: {}", f.display(), code.trim()));
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "platform math in the synthesis path (use `libm::…`):\n{}",
        found.join("\n")
    );
}

//! A complete, standalone controller crate: `Cargo.toml`, `src/lib.rs`,
//! the certificate and a README, all deterministic.

use std::path::Path;

use proc_macro2::TokenStream;
use quote::quote;

use crate::display::{num, vec};
use crate::lower::Lowered;
use crate::route::graph::Graph;

/// Where a generated crate's `mpcbf-runtime` comes from.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Runtime {
    /// A copy of the runtime this generator was built with, written into
    /// the crate as `mpcbf-runtime/` (its sources are embedded in the
    /// generator): the crate builds anywhere and offline, against exactly
    /// the runtime its code was generated for, whatever becomes of the
    /// tree the generator was built from. The default.
    #[default]
    Vendored,
    /// A path to an `mpcbf-runtime` crate, relative to the generated crate
    /// or absolute.
    Path(String),
    /// A registry version requirement, e.g. `0.1`.
    Version(String),
    /// A git repository holding `mpcbf-runtime`.
    Git(String),
}

impl Runtime {
    /// Reads `vendored`, `path:P`, `version:V` or `git:URL`; any other text
    /// is a path, as `--runtime P` always was.
    pub fn parse(s: &str) -> Runtime {
        if s == "vendored" {
            Runtime::Vendored
        } else if let Some(v) = s.strip_prefix("version:") {
            Runtime::Version(v.to_string())
        } else if let Some(u) = s.strip_prefix("git:") {
            Runtime::Git(u.to_string())
        } else {
            Runtime::Path(s.strip_prefix("path:").unwrap_or(s).to_string())
        }
    }

    /// The dependency's value in `Cargo.toml`, TOML-quoted.
    fn dependency(&self) -> String {
        let q = |s: &str| format!("{s:?}");
        match self {
            Runtime::Vendored => format!("{{ path = {} }}", q("mpcbf-runtime")),
            Runtime::Path(p) => format!("{{ path = {} }}", q(p)),
            Runtime::Version(v) => q(v),
            Runtime::Git(u) => format!("{{ git = {} }}", q(u)),
        }
    }
}

/// The runtime's sources, `(path under src/, contents)`, embedded by the
/// build script.
const RUNTIME_SOURCES: &[(&str, &str)] = include!(concat!(env!("OUT_DIR"), "/runtime_sources.rs"));

/// The vendored runtime: its manifest and sources under `mpcbf-runtime/`,
/// each behind the generated marker.
fn vendored_runtime(spec_label: &str) -> Vec<(String, String)> {
    let version = mpcbf_runtime::VERSION;
    let marker = super::generated_marker(spec_label);
    let mut out = vec![(
        "mpcbf-runtime/Cargo.toml".to_string(),
        format!(
            "# {marker}\n# mpcbf-runtime {version}, vendored: the runtime this controller was generated for.\n\
             [package]\nname = \"mpcbf-runtime\"\nversion = \"{version}\"\nedition = \"2024\"\n\
             license = \"MIT OR Apache-2.0\"\npublish = false\n\
             description = \"The no_std, allocation-free online part of MPCBF controllers (vendored by mpcbf-gen).\"\n\n\
             [features]\n# Lab hooks (fault injection, probes); firmware never needs them.\nlab = []\n"
        ),
    )];
    for (rel, text) in RUNTIME_SOURCES {
        out.push((
            format!("mpcbf-runtime/src/{rel}"),
            format!("// {marker} (mpcbf-runtime {version}, vendored)\n{text}"),
        ));
    }
    out
}

/// The files of a generated crate, as (relative path, contents), sorted.
/// `certificate_json` is the verified certificate as
/// [`crate::certify::certificate::to_json`] writes it; `runtime` says where its
/// `mpcbf-runtime` comes from (a vendored copy adds its files). With the
/// C API ([`super::Options`]) the crate builds as a static library for C
/// instead of a Rust library, and carries its header and a C example.
pub fn files(
    l: &Lowered,
    g: &Graph,
    certificate_json: &str,
    spec_label: &str,
    runtime: &Runtime,
    opts: &super::Options,
) -> Vec<(String, String)> {
    let name = mpcbf_dsl::naming::package_name(&l.name);
    let mut cargo = format!(
        "# {}\n[package]\nname = \"{name}\"\nversion = \"0.1.0\"\nedition = \"2024\"\npublish = false\n\n[dependencies]\nmpcbf-runtime = {}\n\n# A standalone crate, even when generated inside another workspace.\n[workspace]\n",
        super::generated_marker(spec_label),
        runtime.dependency()
    );
    if opts.c_api {
        cargo.push_str(C_API_MANIFEST);
    }
    let mut out = vec![
        ("Cargo.toml".into(), cargo),
        ("README.md".into(), readme(l, spec_label, opts)),
        ("certificate.json".into(), certificate_json.to_string()),
    ];
    if *runtime == Runtime::Vendored {
        out.extend(vendored_runtime(spec_label));
    }
    if opts.c_api {
        out.push((
            super::c_header::path(l),
            super::c_header::header(l, spec_label),
        ));
        out.push((
            super::c_example::PATH.into(),
            super::c_example::source(l, spec_label),
        ));
        out.push((
            super::c_example::MAKEFILE.into(),
            super::c_example::makefile(l, spec_label),
        ));
        out.push((
            super::c_example::cmake_config_path(&mpcbf_dsl::naming::crate_name(&l.name)),
            super::c_example::cmake_config(l, spec_label),
        ));
    }
    out.push(("src/lib.rs".into(), lib(l, g, spec_label, opts)));
    out.sort();
    out
}

/// The manifest's part for the C API: a static library with no unwinder,
/// optimized across crates as firmware builds are.
const C_API_MANIFEST: &str = "\n# The C API: a static library for C and C++ firmware (include/ has the header).\n\
[lib]\ncrate-type = [\"staticlib\"]\n\n\
# No unwinding across the C boundary; no panic is reachable from the entry\n\
# points anyway (the generator's panic-free link check covers them).\n\
[profile.dev]\npanic = \"abort\"\n\n\
[profile.release]\npanic = \"abort\"\nlto = true\ncodegen-units = 1\n";

/// `src/lib.rs`: the module's items under the crate's own attributes, all
/// as tokens, formatted once.
fn lib(l: &Lowered, g: &Graph, spec_label: &str, opts: &super::Options) -> String {
    let doc = format!(
        " The `{}` controller generated by mpcbf-gen from `{spec_label}`: see the README.",
        l.name
    );
    let items: TokenStream = super::items(l, g, opts);
    // A static library is a final artifact, so it needs a panic handler.
    // None is reachable from the C entry points; if one were, the
    // controller would halt in place (as `panic-halt` does), for the
    // watchdog to reset the board.
    let handler = opts.c_api.then(|| {
        quote! {
            /// Unreachable from the C entry points (a link check proves it); halts.
            #[cfg(not(test))]
            #[panic_handler]
            fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
                loop {
                    core::hint::spin_loop();
                }
            }
        }
    });
    let tokens = quote! {
        #![doc = #doc]
        #![no_std]
        #items
        #handler
    };
    super::format_file(l, spec_label, tokens)
}

fn readme(l: &Lowered, spec_label: &str, opts: &super::Options) -> String {
    let mut s = format!(
        "<!-- {} -->\n# `{}` controller\n\n",
        super::generated_marker(spec_label),
        l.name
    );
    s.push_str(&format!(
        "A `no_std`, allocation-free MPCBF controller for `{}`: {} states ({}), {} inputs ({}), horizon {}, \
         generated from `{spec_label}` (sha256 `{}`).\n\n",
        l.name,
        l.dims.nx,
        l.states.join(", "),
        l.dims.nu,
        l.inputs.join(", "),
        l.dims.horizon,
        l.spec_sha256.chars().take(16).collect::<String>()
    ));
    s.push_str(&format!(
        "```rust,ignore\nlet mut storage = {0}::Storage::new();\nlet mut controller = storage.controller(mpcbf_runtime::Settings::default())?;\nlet mut u = [0.0; {1}];\nlet status = controller.step(&x, &mut u); // or controller.filter(&x, &u_ref, &mut u)\n```\n\n",
        mpcbf_dsl::naming::crate_name(&l.name),
        l.dims.nu
    ));
    if opts.c_api {
        let p = super::c_api::prefix(&l.name);
        s.push_str(&format!(
            "## From C\n\nThis crate builds as a static library: `cargo build --release` writes \
             `target/release/lib{crate_name}.a`, declared by `{header}`. `examples/c/closed_loop.c` runs every \
             scenario in a closed loop (`make -C examples/c`):\n\n\
             ```c\nstatic {p}_controller c;\n{p}_init(&c, NULL);\ndouble u[{up}_NU];\n\
             {p}_status s = {p}_step(&c, x, u); /* certified when {up}_STATUS_IS_CERTIFIED(s) */\n```\n\n",
            crate_name = mpcbf_dsl::naming::crate_name(&l.name),
            header = super::c_header::path(l),
            up = p.to_ascii_uppercase(),
        ));
    }
    s.push_str("## Certificate\n\nEvery terminal set was verified without the SDP solver on the discretized model (`certificate.json`):\n\n");
    s.push_str("| set | center | ū | volume | semi-axes | invariance margin | min safe-set margin | contraction λ | steps to V ≤ 0.01 |\n|---|---|---|---|---|---|---|---|---|\n");
    for set in &l.sets {
        let m = &set.facts.margins;
        let min_safe = m.safe_set.iter().copied().fold(f64::INFINITY, f64::min);
        let (lambda, steps) = match &set.facts.contraction {
            Some(r) => (
                num(r.lambda),
                r.steps_within(0.01)
                    .map_or("none".to_string(), |t| t.to_string()),
            ),
            None => ("none".to_string(), "none".to_string()),
        };
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {lambda} | {steps} |\n",
            set.fixed_point,
            vec(&set.center),
            vec(&set.input),
            num(set.facts.volume),
            vec(&set.facts.semi_axes),
            num(m.invariance),
            num(min_safe)
        ));
    }
    s.push_str("\nThe contraction columns: each local law satisfies `V(δ⁺) ≤ λ·V(δ) + μ` on its set (`V(δ) = (x − x̄)ᵀP(x − x̄)`), verified from the certificate, so from anywhere in the set the law alone reaches `V ≤ 0.01` within the steps given.\n");
    s.push_str("\nEach step applies a plan only after rolling it out on the exact model and checking every input bound, every safe-set constraint and the terminal set; otherwise the Theorem 1 fallback. The returned `Status` says which.\n");
    s
}

/// Whether an existing file's contents were written by mpcbf-gen: its first
/// line carries the `@generated by mpcbf-gen` marker, or, for the
/// certificate (JSON has no comments), it is a certificate.
pub fn is_generated(rel: &str, existing: &str) -> bool {
    if rel.ends_with(".json") {
        return serde_json::from_str::<crate::certify::certificate::Certificate>(existing).is_ok();
    }
    existing
        .lines()
        .next()
        .is_some_and(|l| l.contains("@generated by mpcbf-gen"))
}

/// The files of `files` that already exist in `dir` and were not written by
/// mpcbf-gen (or cannot be read): writing the crate would overwrite them.
pub fn foreign(dir: &Path, files: &[(String, String)]) -> Vec<std::path::PathBuf> {
    files
        .iter()
        .map(|(rel, _)| (rel, dir.join(rel)))
        .filter(|(_, path)| path.exists())
        .filter(|(rel, path)| {
            !std::fs::read_to_string(path).is_ok_and(|text| is_generated(rel, &text))
        })
        .map(|(_, path)| path)
        .collect()
}

/// Writes the crate into `dir`, each file only if its bytes changed. The
/// vendored runtime's sources (`mpcbf-runtime/src`) belong to the crate as
/// a whole: a `.rs` file there that this runtime no longer has (a module
/// that became a folder, say) is removed, or it would break the build.
pub fn write(dir: &Path, files: &[(String, String)]) -> std::io::Result<()> {
    for (rel, text) in files {
        crate::files::write_if_changed(&dir.join(rel), text)?;
    }
    let vendored = "mpcbf-runtime/src/";
    if files.iter().any(|(rel, _)| rel.starts_with(vendored)) {
        let keep: std::collections::BTreeSet<std::path::PathBuf> =
            files.iter().map(|(rel, _)| dir.join(rel)).collect();
        remove_stale(&dir.join(vendored), &keep)?;
    }
    Ok(())
}

/// Removes the `.rs` files under `root` that are not in `keep`.
fn remove_stale(
    root: &Path,
    keep: &std::collections::BTreeSet<std::path::PathBuf>,
) -> std::io::Result<()> {
    for entry in std::fs::read_dir(root)? {
        let path = entry?.path();
        if path.is_dir() {
            remove_stale(&path, keep)?;
        } else if path.extension().is_some_and(|e| e == "rs") && !keep.contains(&path) {
            std::fs::remove_file(&path)?;
        }
    }
    Ok(())
}

//! The firmware API is free of lab switches (docs/architecture.md, "The
//! firmware API holds what firmware needs"): `Settings` and the C ABI's
//! `CSettings` hold what firmware tunes, and the lab's switches, the status
//! they lead to and the benchmark probes exist only under the runtime's
//! `lab` feature. Feature unification hides this from a workspace build
//! (the lab crates turn `lab` on), so it is checked on the source, where
//! each of those items must sit under `#[cfg(feature = "lab")]`, itself or
//! through an enclosing item.

mod common;

use std::path::{Path, PathBuf};

use common::source::{is_ident, strip, without_inline_tests};

/// What firmware tunes, in `Settings` (the solver's own in `ipm::Settings`).
const FIRMWARE_SETTINGS: [&str; 5] = [
    "solver",
    "scp_iters",
    "safe_margin",
    "terminal_margin",
    "filter_regularization",
];

/// `ipm::Settings`' fields the C API flattens into `CSettings`.
const SOLVER_SETTINGS: [&str; 4] = ["max_iter", "tol", "gap_tol", "split_cold"];

/// Items only the lab may see, by the file that defines them.
const LAB_ONLY: [(&str, &str); 12] = [
    ("controller/mod.rs", "HorizonOnly"),
    ("controller/mod.rs", "pub use lab::Switches"),
    ("lib.rs", "Switches"),
    ("ffi/mod.rs", "HorizonOnly"),
    ("controller/lab.rs", "fn set_switches"),
    ("controller/lab.rs", "fn last_work"),
    ("controller/lab.rs", "fn solver_written"),
    ("controller/lab.rs", "fn horizon_only"),
    ("controller/lab.rs", "fn inject_warm_fault"),
    ("controller/lab.rs", "fn warm_stats"),
    ("controller/mod.rs", "pub use lab::{WarmFault, WarmStats}"),
    ("lib.rs", "WarmFault"),
];

/// The attribute that gates an item on the feature.
const GATE: &str = "#[cfg(feature = \"lab\")]";

/// A runtime file as written, and without comments, strings and inline
/// tests (lines kept in place).
fn runtime(file: &str) -> (String, String) {
    let path: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../mpcbf-runtime/src")
        .join(file);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    let code = without_inline_tests(&strip(&text));
    (text, code)
}

/// The names of the fields of `pub struct NAME { … }` in `code`.
fn fields(code: &str, name: &str) -> Vec<String> {
    let head = format!("pub struct {name} {{");
    let at = code.find(&head).unwrap_or_else(|| panic!("no `{head}`")) + head.len();
    let end = at + code[at..].find("\n}").expect("the struct's end");
    code[at..end]
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub "))
        .filter_map(|l| l.split(':').next())
        .map(|f| f.trim().to_string())
        .collect()
}

/// Whether the item at byte `at` of `code` (stripped, lines in place), or
/// an item enclosing it, is gated on the `lab` feature: its attribute lines
/// in `text` (directly above it, doc comments and blank lines between)
/// hold [`GATE`].
fn gated(text: &str, code: &str, at: usize) -> bool {
    let line = |i: usize| code[..i].matches('\n').count();
    let mut starts = vec![line(at)];
    // Each enclosing block's opening line.
    let mut depth = 0i32;
    for (i, c) in code[..at].char_indices().rev() {
        match c {
            '}' => depth += 1,
            '{' if depth == 0 => starts.push(line(i)),
            '{' => depth -= 1,
            _ => {}
        }
    }
    let lines: Vec<&str> = text.lines().map(str::trim).collect();
    starts.into_iter().any(|start| {
        lines[..start]
            .iter()
            .rev()
            .take_while(|l| l.is_empty() || l.starts_with("#[") || l.starts_with("//"))
            .any(|l| *l == GATE)
    })
}

/// Every occurrence of `needle` in `code` as a whole word.
fn occurrences<'a>(code: &'a str, needle: &'a str) -> impl Iterator<Item = usize> + 'a {
    code.match_indices(needle)
        .map(|(at, _)| at)
        .filter(move |&at| {
            let before = code[..at].chars().next_back();
            let after = code[at + needle.len()..].chars().next();
            !before.is_some_and(is_ident) && !after.is_some_and(is_ident)
        })
}

#[test]
fn settings_hold_what_firmware_tunes() {
    let (_, controller) = runtime("controller/mod.rs");
    assert_eq!(fields(&controller, "Settings"), FIRMWARE_SETTINGS);
    let (_, ffi) = runtime("ffi/mod.rs");
    for f in fields(&ffi, "CSettings") {
        assert!(
            FIRMWARE_SETTINGS.contains(&f.as_str()) || SOLVER_SETTINGS.contains(&f.as_str()),
            "CSettings::{f} is not a firmware setting"
        );
    }
}

#[test]
fn the_lab_switches_status_and_probes_exist_only_under_the_feature() {
    for (file, needle) in LAB_ONLY {
        let (text, code) = runtime(file);
        let found: Vec<usize> = occurrences(&code, needle).collect();
        assert!(!found.is_empty(), "{file}: no `{needle}`");
        for at in found {
            let line = code[..at].lines().count();
            assert!(
                gated(&text, &code, at),
                "{file}:{line}: `{needle}` is not under {GATE}"
            );
        }
    }
}

/// The gate test sees an ungated item, a gated one, and one gated through
/// its `impl` block.
#[test]
fn the_gate_check_can_fail() {
    let code = "pub struct A;\n\n#[cfg(feature = \"lab\")]\n/// B.\n#[derive(Debug)]\npub struct B;\n\n\
                #[cfg(feature = \"lab\")]\nimpl A {\n    fn c() {\n        x();\n    }\n}\n\
                impl B {\n    fn d() {}\n}\n";
    let stripped = strip(code);
    let gated = |s: &str| gated(code, &stripped, stripped.find(s).unwrap());
    assert!(!gated("pub struct A"));
    assert!(gated("pub struct B"));
    assert!(gated("x()"));
    assert!(!gated("fn d"));
}

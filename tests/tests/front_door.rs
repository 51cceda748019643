//! The compiler's thin front door (docs/architecture.md, "A thin front
//! door"): the CLI, the lab, the Python package and the firmware example
//! use `mpcbf_codegen`'s top-level API only, never one of its passes'
//! modules. A workspace build unifies features, and this crate turns the
//! compiler's `internals` on, so a build alone would not notice a crate
//! reaching in; the sources are checked instead.

mod common;

use std::path::Path;

use common::source::{ident, rust_files, strip, without_inline_tests};

/// The compiler's modules, public only with its `internals` feature.
const PASSES: [&str; 8] = [
    "builder", "certify", "display", "emit", "files", "interp", "lower", "route",
];

/// The sources that must use the front door alone.
const USERS: [&str; 7] = [
    "mpcbf-cli/src",
    "mpcbf-cli/tests",
    "mpcbf-sim/src",
    "mpcbf-sim/tests",
    "mpcbf-py/src",
    "tests/firmware",
    "tests/examples",
];

/// The first path segment after every `mpcbf_codegen::` in `code`, and
/// each one a `use mpcbf_codegen::{…}` list names.
fn reached(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (at, m) in code.match_indices("mpcbf_codegen::") {
        let rest = &code[at + m.len()..];
        if let Some(list) = rest.strip_prefix('{') {
            let mut depth = 0;
            let mut item = String::new();
            for c in list.chars() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.push(ident(item.trim()).to_string());
                        item.clear();
                        continue;
                    }
                    _ => {}
                }
                item.push(c);
            }
            out.push(ident(item.trim()).to_string());
        } else {
            out.push(ident(rest).to_string());
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

/// Where `code` reaches into a pass: the modules it names.
fn reaches_in(code: &str) -> Vec<String> {
    reached(code)
        .into_iter()
        .filter(|s| PASSES.contains(&s.as_str()))
        .collect()
}

#[test]
fn the_cli_and_the_lab_use_the_front_door_only() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut found = Vec::new();
    for dir in USERS {
        for path in rust_files(&root.join(dir)) {
            let code = without_inline_tests(&strip(&std::fs::read_to_string(&path).unwrap()));
            for m in reaches_in(&code) {
                found.push(format!("{}: mpcbf_codegen::{m}", path.display()));
            }
        }
    }
    assert!(
        found.is_empty(),
        "reach into the compiler's passes:\n{}",
        found.join("\n")
    );
}

/// The check sees a path, a `use` list and a nested list, and lets the
/// top-level API through.
#[test]
fn the_check_can_fail() {
    assert_eq!(
        reaches_in("let c = mpcbf_codegen::lower::dims(p, 3);"),
        ["lower"]
    );
    assert_eq!(
        reaches_in("use mpcbf_codegen::{Compiled, certify::tube::Tube, emit::{krate}};"),
        ["certify", "emit"]
    );
    assert!(reaches_in("use mpcbf_codegen::{Compiled, SynthOptions, nonzeros};").is_empty());
    assert!(reaches_in("mpcbf_codegen::compile(p, None, &o)").is_empty());
}

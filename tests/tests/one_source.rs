//! One source of each fact (docs/architecture.md, "One source of each
//! fact"): the sample time is read, and the discretization described, only
//! in `mpcbf-dsl/src/sampling.rs`, and the continuous-time field is built
//! only there, so the sampling-gap proof and the lab's continuous plant
//! integrate the same field and no reader picks its own default for `dt`.

mod common;

use std::path::Path;

use common::source::{rust_files, strip, without_inline_tests};

/// The crates whose sources are searched.
const CRATES: [&str; 7] = [
    "mpcbf-dsl",
    "mpcbf-codegen",
    "mpcbf-runtime",
    "mpcbf-sim",
    "mpcbf-cli",
    "mpcbf-py",
    "mpcbf-lapack",
];

/// The one file allowed to hold each fact.
const OWNER: &str = "mpcbf-dsl/src/sampling.rs";

/// Where the validator builds the section, which is writing, not reading.
const BUILDERS: [&str; 2] = [
    "mpcbf-dsl/src/validate/dynamics.rs",
    "mpcbf-dsl/src/validate/polynomial_dynamics.rs",
];

/// Every file of the crates, by its path from the repository's root, as
/// written and as code (comments, strings and inline tests removed).
fn sources() -> Vec<(String, String, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut out = Vec::new();
    for krate in CRATES {
        for path in rust_files(&root.join(krate).join("src")) {
            let text = std::fs::read_to_string(&path).unwrap();
            let code = without_inline_tests(&strip(&text));
            let name = path
                .strip_prefix(&root)
                .unwrap()
                .to_string_lossy()
                .replace('\\', "/");
            out.push((name, text, code));
        }
    }
    out
}

/// The files outside [`OWNER`] (and `skip`) where `found` says a fact is.
fn holders(skip: &[&str], found: impl Fn(&str, &str) -> bool) -> Vec<String> {
    sources()
        .into_iter()
        .filter(|(name, _, _)| name != OWNER && !skip.contains(&name.as_str()))
        .filter(|(_, text, code)| found(text, code))
        .map(|(name, _, _)| name)
        .collect()
}

#[test]
fn the_sample_time_is_read_in_one_place() {
    let readers = holders(&BUILDERS, |_, code| code.contains("discretization.dt"));
    assert!(readers.is_empty(), "read `discretization.dt`: {readers:?}");
}

#[test]
fn the_discretization_is_described_by_one_writer() {
    // The words of the label, in any string of the code.
    let writers = holders(&[], |text, _| {
        [
            "with dt = {",
            "hold, dt = {",
            "Euler, dt = {",
            "hold with dt",
            "Euler with dt",
        ]
        .iter()
        .any(|w| text.contains(w))
    });
    assert!(writers.is_empty(), "write the dt label: {writers:?}");
}

#[test]
fn the_continuous_field_is_built_in_one_place() {
    // Building `A x + B u + c` as polynomials, or evaluating it by hand.
    let builders = holders(&[], |_, code| {
        code.contains("Polynomial::var(n, j).scale(model.a") || code.contains("m.a[(i, j)] * x[j]")
    });
    assert!(
        builders.is_empty(),
        "build the continuous field: {builders:?}"
    );
    let owner =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(OWNER))
            .unwrap();
    assert!(owner.contains("pub fn continuous_field"));
}

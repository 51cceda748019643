//! Every malformed spec in `tests/bad/` is rejected with the diagnostic its
//! header promises, and its rendered message is kept as a snapshot.
//!
//! Each file starts with `# expect: CODE[,CODE…]`; the test checks the codes
//! exactly, so a snapshot can never silently drift to a different error.

use std::fs;

use mpcbf_tests::{relative, root};

/// A malformed example as text (lossily: some are not UTF-8 on purpose).
fn read(path: &std::path::Path) -> String {
    String::from_utf8_lossy(&fs::read(path).unwrap()).into_owned()
}

fn expected_codes(source: &str) -> Vec<String> {
    let line = source.lines().next().unwrap_or_default();
    let codes = line
        .strip_prefix("# expect: ")
        .unwrap_or_else(|| panic!("first line must be `# expect: CODE`, got {line:?}"));
    codes.split(',').map(|c| c.trim().to_string()).collect()
}

#[test]
fn every_malformed_spec_gets_its_diagnostic() {
    insta::glob!("../bad", "*.mpcbf", |path| {
        // Bytes, not text: some examples are not UTF-8 on purpose.
        let bytes = fs::read(path).unwrap();
        let source = String::from_utf8_lossy(&bytes).into_owned();
        let file = relative(path);
        // What `check` runs: validation, then the checks that need no
        // solver (E0301 on polynomial dynamics needs the safe set's box).
        let errors = match mpcbf_codegen::load_bytes(&bytes, &file) {
            Ok(_) => panic!("{file} was accepted but should fail"),
            Err(e) => e.diagnostics().expect("a spec error, not I/O").clone(),
        };
        let mut got: Vec<String> = errors
            .codes()
            .iter()
            .map(|c| c.as_str().to_string())
            .collect();
        got.dedup();
        assert_eq!(
            got,
            expected_codes(&source),
            "{file}: wrong diagnostics\n{errors}"
        );
        for d in &errors.errors {
            assert!(!d.labels.is_empty(), "{file}: {} has no span", d.code);
            assert!(d.span().end <= source.len(), "{file}: span past the end");
        }
        let rendered = errors.render_plain();
        // The location is part of every headline, as file:line:col.
        assert!(
            rendered.contains(&format!("{file}:")),
            "{file}: no file:line:col in\n{rendered}"
        );
        insta::assert_snapshot!(rendered);
    });
}

/// Every spec in `tests/unsynthesizable/` passes validation and fails in
/// the tube check or synthesis with the diagnostics its header promises,
/// each located at its fixed point; the rendered messages are snapshots.
#[test]
fn every_unsynthesizable_spec_gets_its_diagnostic() {
    insta::glob!("../unsynthesizable", "*.mpcbf", |path| {
        let bytes = fs::read(path).unwrap();
        let source = String::from_utf8_lossy(&bytes).into_owned();
        let file = relative(path);
        // What `mpcbf_codegen::load` runs, with the file named as shown.
        let problem = mpcbf_dsl::compile_bytes(&bytes, &file)
            .unwrap_or_else(|d| panic!("{file} must pass validation:\n{d}"));
        let errors = match mpcbf_codegen::certify::precheck(&problem) {
            Err(d) => d,
            Ok(()) => {
                match mpcbf_codegen::certify::synth::synthesize(&problem, &Default::default()) {
                    Ok(_) => panic!("{file} was synthesized but should fail"),
                    Err(e) => e.diagnostics(&problem).expect("a spec has a source map"),
                }
            }
        };
        let mut got: Vec<String> = errors
            .codes()
            .iter()
            .map(|c| c.as_str().to_string())
            .collect();
        got.dedup();
        assert_eq!(got, expected_codes(&source), "{file}\n{errors}");
        for d in &errors.errors {
            // Located at the fixed point's entry, inside the spec.
            assert!(
                d.span().end > d.span().start,
                "{file}: {} is unlocated",
                d.code
            );
            assert!(d.span().end <= source.len(), "{file}: span past the end");
            assert!(d.hint.is_some(), "{file}: {} has no hint", d.code);
        }
        let rendered = errors.render_plain();
        assert!(
            rendered.contains(&format!("{file}:")),
            "{file}: no file:line:col in\n{rendered}"
        );
        insta::assert_snapshot!(rendered);
    });
}

/// The catalogues: specs `check` rejects, and specs it accepts that
/// synthesis (or the tube check) cannot give a set.
const CATALOGUES: [&str; 2] = ["bad", "unsynthesizable"];

/// Codes no spec triggers deterministically, with why; every other code
/// has an example.
const WITHOUT_EXAMPLE: &[(&str, &str)] = &[
    (
        "E1003",
        "the nominal programs are homogeneous in the set's size, so around an interior point with \
         a stabilizable linearization a small enough set satisfies them: infeasibility takes \
         polynomial dynamics whose SOS programs fail, or numerical trouble, and a named point's \
         failed robust search is reported as E1004",
    ),
    (
        "E1006",
        "it takes a program the solver cannot finish (badly scaled data, Clarabel's iteration \
         cap); `tiny_time_step_is_solved_or_rejected_with_a_reason` in \
         mpcbf-codegen/tests/synth.rs accepts it as an outcome",
    ),
    (
        "E1007",
        "the certify loop shrinks a solver's set until every exact check passes, so this is \
         reached only if the solver's answer is wrong beyond 40 shrinks; the tamper tests in \
         mpcbf-codegen/tests/synth.rs exercise the same verification",
    ),
];

fn catalogue_files() -> Vec<(String, std::path::PathBuf)> {
    let mut files = Vec::new();
    for dir in CATALOGUES {
        for entry in fs::read_dir(root().join("tests").join(dir)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "mpcbf") {
                files.push((dir.to_string(), path));
            }
        }
    }
    files.sort();
    files
}

#[test]
fn catalogue_covers_every_code() {
    let mut seen = std::collections::BTreeSet::new();
    for (_, path) in catalogue_files() {
        seen.extend(expected_codes(&read(&path)));
    }
    let missing: Vec<&str> = mpcbf_dsl::Code::ALL
        .iter()
        .map(|c| c.as_str())
        .filter(|c| !seen.contains(*c))
        .filter(|c| !WITHOUT_EXAMPLE.iter().any(|(w, _)| w == c))
        .collect();
    assert!(
        missing.is_empty(),
        "codes without an example in tests/bad or tests/unsynthesizable: {missing:?}"
    );
    // An exception that gained an example is no exception.
    for (code, _) in WITHOUT_EXAMPLE {
        assert!(
            !seen.contains(*code),
            "{code} has an example now; drop it from WITHOUT_EXAMPLE"
        );
    }
}

/// `docs/errors.md`, the catalogue of every diagnostic, is generated from
/// `tests/bad/` and the reviewed snapshots of their rendered messages, so it
/// cannot drift from what users see. Regenerate it with
/// `INSTA_UPDATE=always cargo test -p mpcbf-tests --test diagnostics`.
#[test]
fn errors_catalogue_is_generated_from_the_snapshots() {
    let files = catalogue_files();
    let mut doc = String::from(
        "# Diagnostics\n\n\
         <!-- Generated by tests/tests/diagnostics.rs from tests/bad/, tests/unsynthesizable/\n\
         and the snapshots of their rendered messages; do not edit. Regenerate with\n\
         `INSTA_UPDATE=always cargo test -p mpcbf-tests --test diagnostics`. -->\n\n\
         Every error `mpcbf-gen` reports on a spec has a stable code, a span\n\
         (file:line:col) and a hint. Below, each code with a spec that\n\
         triggers it and the message exactly as rendered, without colors.\n\n\
         - `E0001`–`E0901`: `mpcbf-gen check` (and every other command) rejects the\n  \
         spec (examples in `tests/bad/`).\n\
         - `E1001`–`E1007`: the spec is valid, but a named fixed point can get no\n  \
         verified set. `E1005` is found by `check` already (it needs the tube, not\n  \
         the solver), and the CLI prints the summary's lines it depends on (the\n  \
         dynamics, the sampling bound, the disturbance and its tube, the horizon)\n  \
         before it; the others by `synth`, generation or a build, which report\n  \
         every failing point in one run (examples in `tests/unsynthesizable/`). An\n  \
         `auto` point with such a cause is dropped with it instead (docs/routing.md).\n\n\
         Exit code 1 means the spec was rejected; 2 means the file could not be read.\n\n",
    );
    for code in mpcbf_dsl::Code::ALL {
        doc.push_str(&format!(
            "- [`{}`](#{}): {}\n",
            code.as_str(),
            code.as_str().to_lowercase(),
            code.title()
        ));
    }
    doc.push('\n');
    for code in mpcbf_dsl::Code::ALL {
        let title = code.title();
        let mut chars = title.chars();
        let title: String = chars
            .next()
            .map(|c| c.to_uppercase().chain(chars).collect())
            .unwrap_or_default();
        doc.push_str(&format!("## {}\n\n{title}.\n\n", code.as_str()));
        if let Some((_, why)) = WITHOUT_EXAMPLE.iter().find(|(c, _)| *c == code.as_str()) {
            doc.push_str(&format!(
                "No spec triggers it deterministically: {why}.\n\n"
            ));
            continue;
        }
        // The example: the first file expecting this code alone, else the
        // first that expects it at all.
        let expecting: Vec<_> = files
            .iter()
            .filter(|(_, p)| expected_codes(&read(p)).contains(&code.as_str().to_string()))
            .collect();
        let (dir, example) = expecting
            .iter()
            .find(|(_, p)| expected_codes(&read(p)).len() == 1)
            .or(expecting.first())
            .copied()
            .unwrap_or_else(|| panic!("{} has no example", code.as_str()));
        let name = example.file_name().unwrap().to_string_lossy().to_string();
        let source = read(example);
        let test = if dir == "bad" {
            "every_malformed_spec_gets_its_diagnostic"
        } else {
            "every_unsynthesizable_spec_gets_its_diagnostic"
        };
        let snap_path = root().join(format!(
            "tests/tests/snapshots/diagnostics__{test}@{name}.snap"
        ));
        let snap = fs::read_to_string(&snap_path)
            .unwrap_or_else(|_| panic!("no snapshot {}", snap_path.display()));
        // The snapshot body follows the second `---` line of its header.
        let body = snap
            .splitn(3, "---\n")
            .nth(2)
            .unwrap_or_default()
            .trim_end();
        doc.push_str(&format!(
            "`tests/{dir}/{name}`:\n\n```text\n{}\n```\n\n```text\n{body}\n```\n\n",
            source.trim_end()
        ));
        // Every other spec with this code, by the comment it opens with,
        // so each unsupported combination has its line here.
        let others: Vec<String> = expecting
            .iter()
            .filter(|(_, p)| p != example)
            .map(|(d, p)| {
                let text = read(p);
                let why: Vec<&str> = text
                    .lines()
                    .skip(1)
                    .take_while(|l| l.starts_with('#'))
                    .map(|l| l.trim_start_matches('#').trim())
                    .collect();
                format!(
                    "- `tests/{d}/{}`: {}\n",
                    p.file_name().unwrap().to_string_lossy(),
                    why.join(" ")
                )
            })
            .collect();
        if !others.is_empty() {
            doc.push_str("Also:\n\n");
            doc.extend(others);
            doc.push('\n');
        }
    }
    let path = root().join("docs/errors.md");
    if std::env::var("INSTA_UPDATE").is_ok_and(|v| v == "always") {
        fs::write(&path, &doc).unwrap();
    }
    let current = fs::read_to_string(&path).unwrap_or_default();
    assert!(
        current == doc,
        "docs/errors.md is out of date; regenerate it with `INSTA_UPDATE=always cargo test -p mpcbf-tests --test diagnostics`"
    );
}

/// The code table of docs/spec-language.md lists every code the language
/// defines, in order, with its title, and nothing else.
#[test]
fn the_spec_language_code_table_is_complete() {
    let doc = fs::read_to_string(root().join("docs/spec-language.md")).unwrap();
    let table: Vec<String> = doc
        .lines()
        .filter(|l| l.starts_with("| E"))
        .map(str::to_string)
        .collect();
    let expected: Vec<String> = mpcbf_dsl::Code::ALL
        .iter()
        .map(|c| format!("| {} | {} |", c.as_str(), c.title()))
        .collect();
    assert_eq!(table, expected);
}

//! Every malformed spec in `tests/bad/` is rejected with the diagnostic its
//! header promises, and its rendered message is kept as a snapshot.
//!
//! Each file starts with `# expect: CODE[,CODE…]`; the test checks the codes
//! exactly, so a snapshot can never silently drift to a different error.

use std::fs;

use mpcbf_tests::{relative, root};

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
        let source = fs::read_to_string(path).unwrap();
        let file = relative(path);
        let errors = match mpcbf_dsl::compile(&source, &file) {
            Ok(_) => panic!("{file} was accepted but should fail"),
            Err(d) => d,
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

#[test]
fn catalogue_covers_every_code() {
    let mut seen = std::collections::BTreeSet::new();
    for entry in fs::read_dir(root().join("tests/bad")).unwrap() {
        let source = fs::read_to_string(entry.unwrap().path()).unwrap();
        seen.extend(expected_codes(&source));
    }
    let missing: Vec<&str> = mpcbf_dsl::Code::ALL
        .iter()
        .map(|c| c.as_str())
        .filter(|c| !seen.contains(*c))
        .collect();
    assert!(
        missing.is_empty(),
        "codes without a malformed example in tests/bad: {missing:?}"
    );
}

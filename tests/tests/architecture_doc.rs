//! docs/architecture.md is the map of the code, so it must match the tree:
//! every file it names exists, and every source file of a crate is named
//! in that crate's section of the code map (a folder's `mod.rs` by the
//! folder, `folder/`).
//!
//! A name is a backticked token that ends in `.rs`, `.pest` or `/`. One
//! with a crate's directory or `tests/` in front is read from the
//! repository's root; a shorter one, inside a crate's section, must be the
//! end of a path in that crate (`synth/nominal.rs`, `nominal.rs`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The crates the code map has a section for, by their directory.
const CRATES: [&str; 8] = [
    "mpcbf-dsl",
    "mpcbf-lapack",
    "mpcbf-codegen",
    "mpcbf-sim",
    "mpcbf-cli",
    "mpcbf-py",
    "mpcbf-runtime",
    "tests",
];

/// Every file under `dir` (skipping build output), as paths relative to
/// `dir` with `/` separators.
fn files_under(dir: &Path) -> Vec<String> {
    fn walk(base: &Path, dir: &Path, out: &mut Vec<String>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if matches!(
                name.as_str(),
                "target" | ".git" | "snapshots" | "__pycache__"
            ) {
                continue;
            }
            if p.is_dir() {
                out.push(format!(
                    "{}/",
                    p.strip_prefix(base).unwrap().to_string_lossy()
                ));
                walk(base, &p, out);
            } else {
                out.push(p.strip_prefix(base).unwrap().to_string_lossy().to_string());
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out
}

/// The backticked names of files and folders in `text`.
fn names(text: &str) -> Vec<String> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .filter(|t| {
            !t.contains(' ')
                && !t.contains("::")
                && !t.starts_with('-')
                && (t.ends_with(".rs") || t.ends_with(".pest") || (t.ends_with('/') && t.len() > 1))
        })
        .map(String::from)
        .collect()
}

/// The document split into its code map's crate sections, and the rest.
fn sections(doc: &str) -> (String, BTreeMap<String, String>) {
    let mut rest = String::new();
    let mut by_crate: BTreeMap<String, String> = BTreeMap::new();
    let mut current: Option<String> = None;
    for line in doc.lines() {
        if let Some(h) = line.strip_prefix("### `") {
            current = h
                .strip_suffix('`')
                .map(|c| c.trim_end_matches('/').to_string());
        } else if line.starts_with("## ") {
            current = None;
        }
        match &current {
            Some(c) => {
                let s = by_crate.entry(c.clone()).or_default();
                s.push_str(line);
                s.push('\n');
            }
            None => {
                rest.push_str(line);
                rest.push('\n');
            }
        }
    }
    (rest, by_crate)
}

fn rooted(name: &str) -> bool {
    CRATES.iter().any(|c| name.starts_with(&format!("{c}/"))) || name.starts_with("docs/")
}

#[test]
fn every_file_the_architecture_names_exists() {
    let doc = std::fs::read_to_string(root().join("docs/architecture.md")).unwrap();
    let (rest, by_crate) = sections(&doc);
    let mut missing = Vec::new();
    for name in names(&rest) {
        if rooted(&name) && !root().join(&name).exists() {
            missing.push(format!("`{name}` (outside the code map)"));
        }
    }
    for (krate, text) in &by_crate {
        let files = files_under(&root().join(krate));
        for name in names(text) {
            let found = if rooted(&name) {
                root().join(&name).exists()
            } else {
                files
                    .iter()
                    .any(|f| *f == name || f.ends_with(&format!("/{name}")))
            };
            if !found {
                missing.push(format!("`{name}` in the section of `{krate}`"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "docs/architecture.md names files that do not exist:\n{}",
        missing.join("\n")
    );
}

#[test]
fn every_source_file_is_on_the_architecture_map() {
    let doc = std::fs::read_to_string(root().join("docs/architecture.md")).unwrap();
    let (_, by_crate) = sections(&doc);
    let mut unnamed = Vec::new();
    for krate in CRATES.iter().filter(|c| **c != "tests") {
        let text = by_crate
            .get(*krate)
            .unwrap_or_else(|| panic!("docs/architecture.md has no section for `{krate}`"));
        let named = names(text);
        // Each name stands for the files whose path it ends.
        let is_named = |path: &str| {
            named
                .iter()
                .any(|n| path == n || path.ends_with(&format!("/{n}")))
        };
        for f in files_under(&root().join(krate).join("src")) {
            let file = f.rsplit('/').next().unwrap_or(&f);
            let needed = if f.ends_with('/') {
                None
            } else if file == "mod.rs" {
                // A folder's front: the folder is on the map.
                Some(f.trim_end_matches("mod.rs").to_string())
            } else if matches!(file, "lib.rs" | "main.rs") || !f.ends_with(".rs") {
                None
            } else {
                Some(f.clone())
            };
            if let Some(path) = needed
                && !is_named(&path)
            {
                unnamed.push(format!("{krate}/src/{path}"));
            }
        }
    }
    assert!(
        unnamed.is_empty(),
        "source files the code map in docs/architecture.md does not name:\n{}",
        unnamed.join("\n")
    );
}

/// The checks can fail: a name that does not exist, and a file that is not
/// named.
#[test]
fn a_wrong_map_is_caught() {
    let doc = "## Code map\n### `mpcbf-dsl`\n- `parse.rs` and `nowhere.rs`; `validate/`\n";
    let (_, by_crate) = sections(doc);
    let named = names(&by_crate["mpcbf-dsl"]);
    assert_eq!(named, ["parse.rs", "nowhere.rs", "validate/"]);
    let files = files_under(&root().join("mpcbf-dsl"));
    assert!(files.iter().any(|f| f.ends_with("/parse.rs")));
    assert!(!files.iter().any(|f| f.ends_with("/nowhere.rs")));
    // `ast.rs` is a source file this map leaves out.
    assert!(files.iter().any(|f| f == "src/ast.rs") && !named.iter().any(|n| n == "ast.rs"));
}

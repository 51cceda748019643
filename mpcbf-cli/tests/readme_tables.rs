//! The README's closed-loop tables are what `mpcbf-gen compare` prints:
//! each table under a paragraph that names its command
//! (`` `mpcbf-gen compare specs/X.mpcbf` ``) must equal a fresh run of
//! that command row for row, every column but the last (the solve times,
//! which depend on the machine). A table goes stale when a change moves a
//! goal step or a cost, and this test says which and how to regenerate.

use std::path::Path;
use std::process::Command;

/// The header `compare` prints; a README table with another header is a
/// summary written by hand and not checked here.
const HEADER: &str = "| start | controller | N | goal reached (step) | cost | violations | min margin | infeasible steps | solve median / max (µs) |";

/// A row without its last cell.
fn without_times(row: &str) -> String {
    let cells: Vec<&str> = row
        .trim()
        .trim_matches('|')
        .split('|')
        .map(str::trim)
        .collect();
    cells[..cells.len().saturating_sub(1)].join(" | ")
}

/// Each checked table: the spec its command names and the table's rows.
fn tables(readme: &str) -> Vec<(String, Vec<String>)> {
    let mut out = Vec::new();
    let mut spec: Option<String> = None;
    let mut lines = readme.lines().peekable();
    while let Some(line) = lines.next() {
        if let Some(at) = line.find("`mpcbf-gen compare ") {
            let rest = &line[at + "`mpcbf-gen compare ".len()..];
            let cmd = rest.split('`').next().unwrap_or("");
            // Only the plain command: a table made with flags is written by
            // hand or checked where the flags are.
            spec = (!cmd.contains(' ')).then(|| cmd.to_string());
        }
        if line.trim() == HEADER {
            let rows: Vec<String> = lines
                .by_ref()
                .skip(1)
                .take_while(|l| l.starts_with('|'))
                .map(String::from)
                .collect();
            if let Some(s) = spec.take() {
                out.push((s, rows));
            }
        }
    }
    out
}

#[test]
fn the_readme_compare_tables_are_what_compare_prints() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let found = tables(&readme);
    assert!(
        found.len() >= 3,
        "expected the README's compare tables, found {}",
        found.len()
    );
    for (spec, rows) in found {
        let out = Command::new(env!("CARGO_BIN_EXE_mpcbf-gen"))
            .arg("compare")
            .arg(&spec)
            .current_dir(&root)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{spec}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let printed = String::from_utf8(out.stdout).unwrap();
        let fresh: Vec<String> = printed
            .lines()
            .skip_while(|l| l.trim() != HEADER)
            .skip(2)
            .take_while(|l| l.starts_with('|'))
            .map(without_times)
            .collect();
        let committed: Vec<String> = rows.iter().map(|r| without_times(r)).collect();
        assert_eq!(
            committed, fresh,
            "README.md's table for `mpcbf-gen compare {spec}` is stale; paste the command's output \
             (the last column is the machine's solve times)"
        );
    }
}

#[test]
fn a_stale_table_is_caught() {
    let readme = format!(
        "Text (`mpcbf-gen compare specs/linear2d.mpcbf`):\n\n{HEADER}\n|---|\n| a | mpcbf | 10 | yes (343) | 1.0 | 0 | 0.0 | 0 | 1 / 2 |\n\nafter\n"
    );
    let t = tables(&readme);
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].0, "specs/linear2d.mpcbf");
    assert_eq!(
        without_times(&t[0].1[0]),
        "a | mpcbf | 10 | yes (343) | 1.0 | 0 | 0.0 | 0"
    );
}

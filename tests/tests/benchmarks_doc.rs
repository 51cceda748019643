//! Numbers that cannot drift (docs/runtime.md, "Measuring"): measured times
//! live in docs/benchmarks.md alone, which `bash .ci/benchmarks` writes from
//! one run with the machine, the date and the commit at its top; the design
//! documents and the README say what is and why, and docs/runtime.md stays
//! at most [`RUNTIME_MD_LINES`] lines.

use std::path::{Path, PathBuf};

/// The longest docs/runtime.md may be.
const RUNTIME_MD_LINES: usize = 700;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The README and every document but benchmarks.md.
fn documents() -> Vec<(String, String)> {
    let mut out = vec![(
        "README.md".to_string(),
        std::fs::read_to_string(root().join("README.md")).unwrap(),
    )];
    for entry in std::fs::read_dir(root().join("docs")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if name.ends_with(".md") && name != "benchmarks.md" {
            out.push((
                format!("docs/{name}"),
                std::fs::read_to_string(&path).unwrap(),
            ));
        }
    }
    out.sort();
    out
}

/// Whether `line` gives a time measured in `unit`: a digit, then at most
/// one space, then the unit as a word.
fn gives_time(line: &str, unit: &str) -> bool {
    line.match_indices(unit).any(|(at, _)| {
        let before = line[..at].strip_suffix(' ').unwrap_or(&line[..at]);
        let after = line[at + unit.len()..].chars().next();
        before
            .chars()
            .next_back()
            .is_some_and(|c| c.is_ascii_digit())
            && !after.is_some_and(char::is_alphanumeric)
    })
}

/// Where a document quotes a measured time: any number of microseconds (a
/// step's, a solve's), and milliseconds or seconds in a table row (prose
/// names sample times in milliseconds, which are the spec's, not measured).
fn measured_times(text: &str) -> Vec<(usize, String)> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| {
            gives_time(l, "µs")
                || (l.starts_with('|') && (gives_time(l, "ms") || gives_time(l, "s |")))
        })
        .map(|(i, l)| (i + 1, l.to_string()))
        .collect()
}

#[test]
fn measured_times_live_only_in_benchmarks_md() {
    let mut found = Vec::new();
    for (name, text) in documents() {
        for (line, l) in measured_times(&text) {
            found.push(format!("{name}:{line}: {l}"));
        }
    }
    assert!(
        found.is_empty(),
        "measured times outside docs/benchmarks.md:\n{}",
        found.join("\n")
    );
}

#[test]
fn benchmarks_md_says_where_its_numbers_come_from() {
    let text = std::fs::read_to_string(root().join("docs/benchmarks.md")).unwrap();
    assert!(text.starts_with("# Benchmarks\n"));
    for field in [
        "Written by `bash .ci/benchmarks` from one run",
        "- **Machine**: ",
        "- **Date**: ",
        "- **Commit**: ",
        "## The control step",
        "## One subproblem against Clarabel",
        "## The classic box QP against OSQP and TinyMPC",
        "## Synthesis, at build time",
        "## Tails",
        "## Scaling",
    ] {
        assert!(text.contains(field), "docs/benchmarks.md lacks {field:?}");
    }
    // Its figure is there.
    assert!(root().join("docs/img/benchmarks/scaling.svg").exists());
}

#[test]
fn runtime_md_is_design_not_measurements() {
    let text = std::fs::read_to_string(root().join("docs/runtime.md")).unwrap();
    let lines = text.lines().count();
    assert!(
        lines <= RUNTIME_MD_LINES,
        "docs/runtime.md has {lines} lines"
    );
}

/// The detector sees a step time in prose, a build time in a table and
/// lets a sample time in prose pass.
#[test]
fn the_time_check_can_fail() {
    assert_eq!(measured_times("a step takes 11.3 µs here").len(), 1);
    assert_eq!(measured_times("| linear2d | 31.5 ms |").len(), 1);
    assert_eq!(measured_times("| quadrotor | 6.21 s |").len(), 1);
    assert!(measured_times("ten steps of 10 ms each").is_empty());
    assert!(measured_times("| `solve_time.median_us` | its median, µs |").is_empty());
}

//! Every crate's modules import one another without a circle, file by
//! file: `lib.rs` and `main.rs`, each folder's `mod.rs` and every file
//! inside a folder are nodes of their own.
//!
//! Read from the sources (comments and string literals removed), a file
//! imports the module of every path it names:
//! - `crate::a::b::Item` is the deepest module file the path reaches
//!   (`a/b.rs`, else `a/mod.rs`, else `a.rs`); an item the module only
//!   re-exports (`pub use x::Item`) counts as the file that defines it;
//! - `super::…` and `self::…` the same, from the file's own module;
//! - `child::…`, for a module the file declares (`mod child;`).
//!
//! A module's own children are part of it, so a `mod.rs` (or the crate
//! root) that uses its children is no edge, and a child may read what its
//! `mod.rs` defines. Every other edge counts: two siblings that name each
//! other, or a child whose parent imports a module that imports the child,
//! is a circle. The pipeline's order in mpcbf-codegen is checked too
//! (docs/architecture.md, "Imports run one way").

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use common::source::{ident, is_ident, rust_files, strip, without_inline_tests};

/// The crates whose sources are checked.
const CRATES: [&str; 7] = [
    "mpcbf-dsl",
    "mpcbf-lapack",
    "mpcbf-runtime",
    "mpcbf-codegen",
    "mpcbf-sim",
    "mpcbf-cli",
    "mpcbf-py",
];

/// A module path from the crate root: `[]` is `lib.rs` (or `main.rs`).
type ModPath = Vec<String>;

/// One source file: its module path and its code without comments and
/// string literals.
struct File {
    module: ModPath,
    code: String,
}

fn crate_files(root: &Path) -> Vec<File> {
    let src = root.join("src");
    rust_files(&src)
        .into_iter()
        .map(|p| {
            let rel = p.strip_prefix(&src).unwrap();
            let mut module: ModPath = rel
                .iter()
                .map(|s| s.to_string_lossy().trim_end_matches(".rs").to_string())
                .collect();
            if matches!(
                module.last().map(String::as_str),
                Some("mod" | "lib" | "main")
            ) {
                module.pop();
            }
            let code = strip(&std::fs::read_to_string(&p).unwrap());
            File {
                module,
                code: without_inline_tests(&code),
            }
        })
        .collect()
}

/// Every path `prefix::a::b…` in `code`, as its segments after the prefix,
/// with `prefix::{a::b, c}` groups expanded one level deep and
/// `prefix::a::{b, c}` expanded at its end.
fn paths_after(code: &str, prefix: &str) -> Vec<Vec<String>> {
    let pat = format!("{prefix}::");
    let mut out = Vec::new();
    for (i, _) in code.match_indices(&pat) {
        if code[..i]
            .chars()
            .next_back()
            .is_some_and(|c| is_ident(c) || c == ':')
        {
            continue;
        }
        let mut segs = Vec::new();
        let mut rest = &code[i + pat.len()..];
        loop {
            let id = ident(rest);
            if id.is_empty() {
                break;
            }
            segs.push(id.to_string());
            rest = &rest[id.len()..];
            match rest.strip_prefix("::") {
                Some(r) => rest = r,
                None => break,
            }
        }
        if let Some(group) = rest.strip_prefix('{') {
            // Up to the matching brace, split at the commas of depth 0.
            let (mut depth, mut start) = (0, 0);
            let mut parts = Vec::new();
            for (k, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => {
                        parts.push(&group[start..k]);
                        break;
                    }
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        parts.push(&group[start..k]);
                        start = k + 1;
                    }
                    _ => {}
                }
            }
            for part in parts {
                let mut p = segs.clone();
                p.extend(
                    part.trim()
                        .split("::")
                        .map(ident)
                        .take_while(|s| !s.is_empty())
                        .map(String::from),
                );
                out.push(p);
            }
        } else {
            out.push(segs);
        }
    }
    out
}

/// The modules a file declares (`mod x;`, `pub mod x;`, `pub(crate) mod x;`).
fn declared(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (i, _) in code.match_indices("mod ") {
        if code[..i].chars().next_back().is_some_and(is_ident) {
            continue;
        }
        let rest = &code[i + 4..];
        let id = ident(rest.trim_start());
        if !id.is_empty() && rest.trim_start()[id.len()..].trim_start().starts_with(';') {
            out.insert(id.to_string());
        }
    }
    out
}

/// A crate's import graph: file → the files it imports.
fn graph(files: &[File]) -> BTreeMap<ModPath, BTreeSet<ModPath>> {
    let modules: BTreeSet<&ModPath> = files.iter().map(|f| &f.module).collect();
    // Re-exports: (module, item) → the absolute path it stands for.
    let mut reexports: BTreeMap<(ModPath, String), ModPath> = BTreeMap::new();
    for f in files {
        for stmt in f.code.split(';') {
            let s = stmt.trim();
            let body = ["pub use ", "pub(crate) use ", "pub(super) use "]
                .iter()
                .find_map(|p| s.rfind(p).map(|k| &s[k + p.len()..]));
            let Some(body) = body else { continue };
            let first = ident(body);
            let (prefix, base): (&str, ModPath) = match first {
                "crate" => ("crate", Vec::new()),
                "super" => (
                    "super",
                    f.module[..f.module.len().saturating_sub(1)].to_vec(),
                ),
                "self" => ("self", f.module.clone()),
                m if declared(&f.code).contains(m) => {
                    // `pub use child::Item`: relative to this module.
                    let text = format!("self::{body}");
                    for p in paths_after(&text, "self") {
                        if let Some(item) = p.last() {
                            let mut abs = f.module.clone();
                            abs.extend(p.iter().cloned());
                            reexports.insert((f.module.clone(), item.clone()), abs);
                        }
                    }
                    continue;
                }
                _ => continue,
            };
            for p in paths_after(body, prefix) {
                if let Some(item) = p.last() {
                    let mut abs = base.clone();
                    abs.extend(p.iter().cloned());
                    reexports.insert((f.module.clone(), item.clone()), abs);
                }
            }
        }
    }
    // The file an absolute path lands in: the deepest module it reaches,
    // followed through a re-export of the next segment.
    let resolve = |abs: &ModPath| -> Option<ModPath> {
        let mut path = abs.clone();
        for _ in 0..8 {
            let depth = (0..=path.len())
                .rev()
                .find(|&k| modules.contains(&path[..k].to_vec()))?;
            let module = path[..depth].to_vec();
            match path.get(depth) {
                Some(item) => match reexports.get(&(module.clone(), item.clone())) {
                    Some(target) if *target != path[..=depth] => {
                        let mut next = target.clone();
                        next.extend(path[depth + 1..].iter().cloned());
                        path = next;
                    }
                    _ => return Some(module),
                },
                None => return Some(module),
            }
        }
        None
    };
    let mut out = BTreeMap::new();
    for f in files {
        let mut deps = BTreeSet::new();
        let parent = f.module[..f.module.len().saturating_sub(1)].to_vec();
        let mut abs_paths: Vec<ModPath> = paths_after(&f.code, "crate");
        for p in paths_after(&f.code, "super") {
            abs_paths.push(parent.iter().cloned().chain(p).collect());
        }
        for child in declared(&f.code) {
            for p in paths_after(&f.code, &child) {
                abs_paths.push(
                    f.module
                        .iter()
                        .cloned()
                        .chain(std::iter::once(child.clone()))
                        .chain(p)
                        .collect(),
                );
            }
        }
        for abs in abs_paths {
            if let Some(target) = resolve(&abs) {
                // A re-export statement itself is not an import of the
                // module it re-exports from, when that module is a child.
                // A module's own children are part of it: a `mod.rs` (or the
                // crate root) may use them; they in turn may read what it
                // defines. Every other edge is an import.
                if !target.starts_with(&f.module) {
                    deps.insert(target);
                }
            }
        }
        // `pub use child::…` in a crate root or a mod.rs only names the
        // child for the crate's users.
        let own_reexports: BTreeSet<ModPath> = reexports
            .iter()
            .filter(|((m, _), _)| *m == f.module)
            .filter_map(|(_, t)| resolve(t))
            .collect();
        let code_without_reexports: String = f
            .code
            .split(';')
            .filter(|s| {
                let s = s.trim_start();
                !(s.contains("pub use ") || s.contains("pub(crate) use "))
            })
            .collect::<Vec<_>>()
            .join(";");
        let still_used = |t: &ModPath| {
            let name = t.last().map(String::as_str).unwrap_or("");
            code_without_reexports.contains(&format!("{name}::"))
        };
        deps.retain(|t| !own_reexports.contains(t) || still_used(t));
        out.insert(f.module.clone(), deps);
    }
    out
}

fn name(m: &ModPath) -> String {
    if m.is_empty() {
        "crate".into()
    } else {
        m.join("::")
    }
}

/// Every circle of the graph, each as one cycle found by depth-first
/// search (a back edge and the path that closes it).
fn circles(graph: &BTreeMap<ModPath, BTreeSet<ModPath>>) -> Vec<String> {
    fn visit(
        m: &ModPath,
        graph: &BTreeMap<ModPath, BTreeSet<ModPath>>,
        state: &mut BTreeMap<ModPath, u8>,
        path: &mut Vec<ModPath>,
        out: &mut Vec<String>,
    ) {
        match state.get(m) {
            Some(2) => return,
            Some(1) => {
                let at = path.iter().position(|p| p == m).unwrap();
                let mut cycle: Vec<String> = path[at..].iter().map(name).collect();
                cycle.push(name(m));
                out.push(cycle.join(" → "));
                return;
            }
            _ => {}
        }
        state.insert(m.clone(), 1);
        path.push(m.clone());
        for d in graph.get(m).into_iter().flatten() {
            visit(d, graph, state, path, out);
        }
        path.pop();
        state.insert(m.clone(), 2);
    }
    let mut state = BTreeMap::new();
    let mut out = Vec::new();
    for m in graph.keys() {
        visit(m, graph, &mut state, &mut Vec::new(), &mut out);
    }
    out
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn no_crate_has_an_import_circle() {
    let mut found = Vec::new();
    for krate in CRATES {
        let files = crate_files(&root().join(krate));
        assert!(files.len() > 1, "{krate}: no sources found");
        for c in circles(&graph(&files)) {
            found.push(format!("{krate}: {c}"));
        }
    }
    assert!(found.is_empty(), "import circles:\n{}", found.join("\n"));
}

#[test]
fn the_compiler_imports_follow_the_pipeline() {
    let g = graph(&crate_files(&root().join("mpcbf-codegen")));
    let m = |s: &str| -> ModPath { s.split("::").map(String::from).collect() };
    let deps = |s: &str| g.get(&m(s)).unwrap_or_else(|| panic!("no module {s}"));
    let reaches = |from: &str, prefix: &str| deps(from).iter().any(|d| name(d).starts_with(prefix));
    // The crate root only declares and re-exports.
    let lib = std::fs::read_to_string(root().join("mpcbf-codegen/src/lib.rs")).unwrap();
    assert!(
        !strip(&lib).contains("fn "),
        "lib.rs defines a function; passes live in their modules"
    );
    // route probes with the interpreted model over the lowered data.
    assert!(reaches("route", "interp") && reaches("route", "lower"));
    // lower reads the certificate and never the passes after it.
    assert!(reaches("lower", "certify"));
    for later in ["route", "interp", "emit"] {
        assert!(!reaches("lower", later), "lower imports {later}");
    }
    // Nothing in certify reaches a later pass.
    for (module, d) in &g {
        if module.first().map(String::as_str) == Some("certify") {
            for t in d {
                let first = t.first().map(String::as_str).unwrap_or("crate");
                assert!(
                    !matches!(
                        first,
                        "lower" | "route" | "interp" | "emit" | "builder" | "compile"
                    ),
                    "{} imports {}, a later pass",
                    name(module),
                    name(t)
                );
            }
        }
    }
}

#[test]
fn inline_test_modules_are_left_out_and_code_after_them_is_not() {
    let code = strip(
        "use crate::a;\n#[cfg(test)]\nmod tests {\n    use super::*;\n    fn f() { if x { } }\n}\nuse crate::b;\n",
    );
    let kept = without_inline_tests(&code);
    assert!(
        kept.contains("crate::a") && kept.contains("crate::b"),
        "{kept}"
    );
    assert!(!kept.contains("super::*"), "{kept}");
}

/// The analysis sees a circle that is there: two files that name each
/// other, with a re-export in between, or through a parent.
#[test]
fn a_planted_circle_is_found() {
    let file = |m: &str, code: &str| File {
        module: if m.is_empty() {
            Vec::new()
        } else {
            m.split("::").map(String::from).collect()
        },
        code: strip(code),
    };
    let siblings = [
        file("", "mod a; mod b;"),
        file("a", "use crate::b::f; // crate::c is a comment\n"),
        file("b", "pub fn f() { let _ = \"crate::a\"; super::a::g(); }"),
    ];
    assert_eq!(circles(&graph(&siblings)), vec!["a → b → a".to_string()]);
    let through_reexport = [
        file("", "mod a; mod b; pub use b::f;"),
        file("a", "use crate::f;"),
        file("b", "use crate::a::g;"),
    ];
    assert_eq!(
        circles(&graph(&through_reexport)),
        vec!["a → b → a".to_string()]
    );
    let through_the_parent = [
        file("", "mod p; mod q;"),
        file(
            "p",
            "mod c; pub struct Options; fn run() { crate::q::go() }",
        ),
        file("p::c", "use super::Options;"),
        file("q", "pub fn go() { crate::p::c::f() }"),
    ];
    assert_eq!(
        circles(&graph(&through_the_parent)),
        vec!["p → q → p::c → p".to_string()]
    );
    let clean = [
        file("", "mod p; pub use p::run;"),
        file(
            "p",
            "mod c; mod options; pub use options::Options; pub fn run() { c::go() }",
        ),
        file("p::c", "use super::options::Options;"),
        file("p::options", "pub struct Options;"),
    ];
    assert!(circles(&graph(&clean)).is_empty());
}

/// The tube is computed once per pass that needs it from the problem
/// alone: at load (`precheck`, before any certificate), by synthesis (to
/// solve its programs, and for the trial problems of the disturbance
/// bisection) and by verification, which rebuilds it on purpose as the
/// trust boundary. Everything after certify reads the verified
/// certificate's (`Verified::tube`); the only other caller is `check`'s
/// summary, which runs before there is a certificate.
#[test]
fn the_tube_is_built_only_where_it_must_be() {
    let allowed = [
        "mpcbf-codegen/src/certify/precheck.rs",
        "mpcbf-codegen/src/certify/synth/mod.rs",
        "mpcbf-codegen/src/certify/verify/mod.rs",
        "mpcbf-codegen/src/certify/tube/mod.rs",
        "mpcbf-sim/src/report.rs",
    ];
    let mut callers = Vec::new();
    for krate in CRATES {
        let src = root().join(krate).join("src");
        for f in rust_files(&src) {
            let code = without_inline_tests(&strip(&std::fs::read_to_string(&f).unwrap()));
            if code.contains("Tube::of(") {
                callers.push(
                    f.strip_prefix(root())
                        .unwrap()
                        .display()
                        .to_string()
                        .replace("../", ""),
                );
            }
        }
    }
    callers.sort();
    let unexpected: Vec<_> = callers
        .iter()
        .filter(|c| !allowed.iter().any(|a| c.ends_with(a)))
        .collect();
    assert!(
        unexpected.is_empty(),
        "these files build the tube again; read `Verified::tube` instead: {unexpected:?}"
    );
    // And the report and lower read the carried one.
    assert!(
        callers.iter().any(|c| c.ends_with("certify/verify/mod.rs")),
        "{callers:?}"
    );
}

/// The compiler's passes and helpers in the order the drawing lists them:
/// the pipeline first.
const DRAWING_ORDER: [&str; 9] = [
    "certify", "lower", "interp", "route", "emit", "compile", "builder", "files", "display",
];

/// The import drawing of the compiler at the level of its top-level
/// modules, as a Mermaid graph: an arrow `a --> b` for every module `b`
/// that imports from `a` (the data flows along it), in [`DRAWING_ORDER`].
fn drawing(g: &BTreeMap<ModPath, BTreeSet<ModPath>>) -> String {
    let top = |m: &ModPath| m.first().cloned().unwrap_or_default();
    let mut edges = BTreeSet::new();
    for (from, deps) in g {
        for to in deps {
            let (user, used) = (top(from), top(to));
            if !user.is_empty() && !used.is_empty() && user != used {
                edges.insert((used, user));
            }
        }
    }
    let rank = |m: &str| {
        DRAWING_ORDER
            .iter()
            .position(|o| *o == m)
            .unwrap_or(usize::MAX)
    };
    let mut edges: Vec<_> = edges.into_iter().collect();
    edges.sort_by_key(|(a, b)| (rank(a), rank(b)));
    let mut out = String::from("```mermaid\ngraph LR\n");
    for (a, b) in edges {
        out.push_str(&format!("    {a} --> {b}\n"));
    }
    out.push_str("```\n");
    out
}

/// docs/architecture.md draws the compiler's imports; the drawing is
/// computed from the code, so it cannot drift, and it shows the passes in
/// order: every arrow between two passes points down the pipeline.
#[test]
fn the_architecture_doc_draws_the_compilers_imports() {
    let g = graph(&crate_files(&root().join("mpcbf-codegen")));
    let expected = drawing(&g);
    let doc = std::fs::read_to_string(root().join("docs/architecture.md")).unwrap();
    let (begin, end) = ("<!-- imports:begin -->\n", "<!-- imports:end -->");
    let at = doc.find(begin).expect("the drawing's begin marker") + begin.len();
    let to = at + doc[at..].find(end).expect("the drawing's end marker");
    assert_eq!(
        &doc[at..to],
        expected,
        "docs/architecture.md's drawing is stale; it should read:\n{expected}"
    );
    let pipeline = ["certify", "lower", "route", "emit"];
    for line in expected.lines().filter(|l| l.contains("-->")) {
        let (a, b) = line.trim().split_once(" --> ").unwrap();
        let (ra, rb) = (
            pipeline.iter().position(|p| *p == a),
            pipeline.iter().position(|p| *p == b),
        );
        if let (Some(ra), Some(rb)) = (ra, rb) {
            assert!(ra < rb, "{a} --> {b} points up the pipeline");
        }
    }
}

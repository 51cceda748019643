//! The compiler's modules import one another without a circle: read from
//! the sources, every `crate::m` a top-level module names (in code, not in
//! comments) is an edge, and the graph of those edges is acyclic. The
//! crate root (`lib.rs`), which re-exports and chains, is left out.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The top-level modules of `src/` and the text of each (a folder's files
/// together), with comments removed.
fn modules() -> BTreeMap<String, String> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut out = BTreeMap::new();
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        if name == "lib" {
            continue;
        }
        let files: Vec<_> = if path.is_dir() {
            std::fs::read_dir(&path)
                .unwrap()
                .map(|e| e.unwrap().path())
                .collect()
        } else {
            vec![path]
        };
        let mut text = String::new();
        for f in files
            .iter()
            .filter(|f| f.extension().is_some_and(|e| e == "rs"))
        {
            for line in std::fs::read_to_string(f).unwrap().lines() {
                let code = line.split("//").next().unwrap_or("");
                text.push_str(code);
                text.push('\n');
            }
        }
        out.insert(name, text);
    }
    out
}

/// The modules `text` names as `crate::m`.
fn imports(text: &str, names: &BTreeSet<String>) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (i, _) in text.match_indices("crate::") {
        let rest = &text[i + "crate::".len()..];
        let ident: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        if names.contains(&ident) {
            out.insert(ident);
        }
        // `crate::{a, b}` names several at once.
        if let Some(group) = rest.strip_prefix('{') {
            let group = group.split('}').next().unwrap_or("");
            for part in group.split(',') {
                let ident: String = part
                    .trim()
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if names.contains(&ident) {
                    out.insert(ident);
                }
            }
        }
    }
    out
}

#[test]
fn the_module_imports_have_no_circle() {
    let modules = modules();
    let names: BTreeSet<String> = modules.keys().cloned().collect();
    let graph: BTreeMap<&str, BTreeSet<String>> = modules
        .iter()
        .map(|(m, text)| {
            let mut deps = imports(text, &names);
            deps.remove(m);
            (m.as_str(), deps)
        })
        .collect();
    // The pipeline's own order, as docs/architecture.md states it.
    assert!(graph["route"].contains("interp") && graph["route"].contains("lower"));
    assert!(!graph["lower"].contains("graph") && !graph["lower"].contains("interp"));
    assert!(!graph["lower"].contains("route"));
    // Depth-first search for a back edge.
    fn visit<'a>(
        m: &'a str,
        graph: &'a BTreeMap<&'a str, BTreeSet<String>>,
        state: &mut BTreeMap<&'a str, u8>,
        path: &mut Vec<&'a str>,
    ) {
        match state.get(m) {
            Some(2) => return,
            Some(1) => panic!("an import circle: {} → {m}", path.join(" → ")),
            _ => {}
        }
        state.insert(m, 1);
        path.push(m);
        for d in &graph[m] {
            visit(d.as_str(), graph, state, path);
        }
        path.pop();
        state.insert(m, 2);
    }
    let mut state = BTreeMap::new();
    for m in graph.keys() {
        visit(m, &graph, &mut state, &mut Vec::new());
    }
}

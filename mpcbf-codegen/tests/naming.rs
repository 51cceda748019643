//! The system's type must not collide with anything the generated module
//! names: every capitalized name the emitted code defines or uses without a
//! path is in `mpcbf_dsl::naming::TAKEN_TYPE_NAMES` (which validation
//! refuses as a type), unless it has an underscore (a type name never has
//! one), is the solver's kernel type (the system's type followed by
//! `Kernels`, which no system's type can equal) or is a derive macro
//! (macros live in their own namespace).

use std::path::Path;

use mpcbf_dsl::naming::{TAKEN_TYPE_NAMES, type_name};
use proc_macro2::{TokenStream, TokenTree};

/// Derive macros the emitter uses; a type of the same name does not shadow
/// them.
const DERIVES: [&str; 5] = ["Debug", "Clone", "Copy", "PartialEq", "Eq"];

/// Every identifier that starts with a capital letter and is not preceded by
/// `::` (so it is resolved in the module's own scope).
fn unqualified_capitals(tokens: TokenStream, out: &mut Vec<String>) {
    let mut colons = 0;
    for tt in tokens {
        match tt {
            TokenTree::Group(g) => {
                unqualified_capitals(g.stream(), out);
                colons = 0;
            }
            TokenTree::Punct(p) => {
                colons = if p.as_char() == ':' { colons + 1 } else { 0 };
            }
            TokenTree::Ident(id) => {
                let s = id.to_string();
                if colons < 2 && s.starts_with(|c: char| c.is_ascii_uppercase()) {
                    out.push(s);
                }
                colons = 0;
            }
            TokenTree::Literal(_) => colons = 0,
        }
    }
}

#[test]
fn generated_code_names_only_what_validation_reserves() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for name in ["linear2d", "double_integrator", "superellipse", "quadrotor"] {
        let spec = root.join(format!("specs/{name}.mpcbf"));
        let compiled = mpcbf_codegen::compile_committed(&spec).unwrap();
        let (p, src) = (&compiled.problem, compiled.module("x"));
        let tokens: TokenStream = src.parse().expect("generated code tokenizes");
        let mut names = Vec::new();
        unqualified_capitals(tokens, &mut names);
        let own = type_name(&p.name);
        assert!(names.contains(&own), "{name}: the type `{own}` is used");
        for n in &names {
            assert!(
                *n == own
                    || *n == format!("{own}Kernels")
                    || n.contains('_')
                    || DERIVES.contains(&n.as_str())
                    || TAKEN_TYPE_NAMES.contains(&n.as_str()),
                "{name}: the generated code names `{n}` unqualified; add it to TAKEN_TYPE_NAMES"
            );
        }
    }
}

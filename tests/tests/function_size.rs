//! No function in the runtime, the compiler, the language, the CLI or the lab is
//! longer than [`MAX_LINES`] lines, from its `fn` to its closing brace
//! (comments and blank lines inside count; inline test modules do not).
//! A long function is split by the job of each part, as the emitters are
//! split by the section of the artifact each writes.

mod common;

use std::path::Path;

use common::source::{ident, is_ident, rust_files, strip, without_inline_tests};

/// The longest function allowed.
const MAX_LINES: usize = 150;

/// The crates held to it.
const CRATES: [&str; 5] = [
    "mpcbf-runtime",
    "mpcbf-codegen",
    "mpcbf-dsl",
    "mpcbf-cli",
    "mpcbf-sim",
];

/// Every function of `code` with a body: its name, first line and length
/// in lines. `code` is stripped, so braces in strings and comments do not
/// count and lines are where they were.
fn functions(code: &str) -> Vec<(String, usize, usize)> {
    let b = code.as_bytes();
    let mut out = Vec::new();
    for (at, _) in code.match_indices("fn ") {
        if code[..at].chars().next_back().is_some_and(is_ident) {
            continue;
        }
        let name = ident(&code[at + 3..]);
        if name.is_empty() {
            continue;
        }
        // The body opens at the first `{` outside brackets, unless a `;`
        // comes first (a declaration without a body).
        let mut depth = 0i32;
        let mut open = None;
        for (k, &c) in b.iter().enumerate().skip(at + 3 + name.len()) {
            match c {
                b'(' | b'[' => depth += 1,
                b')' | b']' => depth -= 1,
                b';' if depth <= 0 => break,
                b'{' if depth <= 0 => {
                    open = Some(k);
                    break;
                }
                _ => {}
            }
        }
        let Some(open) = open else { continue };
        let mut braces = 0usize;
        let mut close = b.len() - 1;
        for (k, &c) in b.iter().enumerate().skip(open) {
            match c {
                b'{' => braces += 1,
                b'}' => {
                    braces -= 1;
                    if braces == 0 {
                        close = k;
                        break;
                    }
                }
                _ => {}
            }
        }
        let line = |k: usize| code[..k].matches('\n').count() + 1;
        out.push((name.to_string(), line(at), line(close) - line(at) + 1));
    }
    out
}

#[test]
fn no_function_is_longer_than_the_limit() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut long = Vec::new();
    let mut seen = 0;
    for krate in CRATES {
        for f in rust_files(&root.join(krate).join("src")) {
            let code = without_inline_tests(&strip(&std::fs::read_to_string(&f).unwrap()));
            for (name, line, len) in functions(&code) {
                seen += 1;
                if len > MAX_LINES {
                    let rel = f.strip_prefix(&root).unwrap().display().to_string();
                    long.push(format!("{rel}:{line} `{name}`: {len} lines"));
                }
            }
        }
    }
    assert!(
        seen > 500,
        "only {seen} functions found; is the scanner broken?"
    );
    assert!(
        long.is_empty(),
        "functions over {MAX_LINES} lines; split them by job:\n{}",
        long.join("\n")
    );
}

/// The scanner measures what a reader counts: from `fn` to the closing
/// brace, with braces in strings, comments and signatures not miscounted,
/// and lines in comments and strings kept.
#[test]
fn the_scanner_counts_lines_as_written() {
    let code = strip(
        "fn a(x: [u8; 2]) -> u8 {\n    let s = \"}{\";\n    /* {\n */\n    x[0]\n}\nfn b();\n\
         pub(crate) fn c<T>(t: T)\nwhere\n    T: Copy,\n{\n}\n",
    );
    let f = functions(&code);
    assert_eq!(
        f,
        vec![("a".to_string(), 1, 6), ("c".to_string(), 8, 5)],
        "{code}"
    );
}

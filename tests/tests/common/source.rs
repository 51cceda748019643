//! Reading Rust sources as the structure tests need them: code without
//! comments, string literals or inline test modules, with its lines kept
//! where they were (so a line count of the result is one of the file).

/// The newlines of `removed`, so that the lines after it stay in place.
fn newlines(removed: &str, out: &mut String) {
    out.extend(removed.chars().filter(|&c| c == '\n'));
}

/// `text` without `//` and `/* */` comments, string and char literals
/// (their contents could name paths that are not imports, as the
/// emitter's generated code does). Lifetimes (`'a`) are kept.
pub fn strip(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < b.len() {
        let rest = &text[i..];
        if rest.starts_with("//") {
            let end = rest.find('\n').unwrap_or(rest.len());
            i += end;
        } else if rest.starts_with("/*") {
            let end = rest.find("*/").map(|e| e + 2).unwrap_or(rest.len());
            newlines(&rest[..end], &mut out);
            i += end;
        } else if rest.starts_with("r#\"") || rest.starts_with("r\"") {
            let hashes = rest[1..].chars().take_while(|&c| c == '#').count();
            let close = format!("\"{}", "#".repeat(hashes));
            let open = 2 + hashes;
            let end = rest[open..]
                .find(&close)
                .map(|e| open + e + close.len())
                .unwrap_or(rest.len());
            newlines(&rest[..end], &mut out);
            i += end;
            out.push_str("\"\"");
        } else if b[i] == b'"' {
            let mut j = i + 1;
            while j < b.len() && b[j] != b'"' {
                j += if b[j] == b'\\' { 2 } else { 1 };
            }
            newlines(&text[i..(j + 1).min(b.len())], &mut out);
            i = j + 1;
            out.push_str("\"\"");
        } else if b[i] == b'\'' {
            // A char literal ('x', '\n', '\u{..}') or a lifetime ('a).
            let lit = rest[1..]
                .find('\'')
                .filter(|&e| e <= 10 && (e == 1 || rest[1..].starts_with('\\')));
            match lit {
                Some(e) => i += e + 2,
                None => {
                    out.push('\'');
                    i += 1;
                }
            }
        } else {
            let c = rest.chars().next().unwrap();
            out.push(c);
            i += c.len_utf8();
        }
    }
    out
}

/// `code` without its inline `#[cfg(test)] mod … { … }` blocks: a test
/// module's `super::` is the file itself, and tests may read anything.
pub fn without_inline_tests(code: &str) -> String {
    let mut out = String::with_capacity(code.len());
    let mut rest = code;
    while let Some(k) = rest.find("#[cfg(test)]") {
        let after = &rest[k + "#[cfg(test)]".len()..];
        let item = after.trim_start();
        let is_block = (item.starts_with("mod ") || item.starts_with("pub mod "))
            && item.find('{').is_some_and(|b| !item[..b].contains(';'));
        if !is_block {
            out.push_str(&rest[..k + 1]);
            rest = &rest[k + 1..];
            continue;
        }
        out.push_str(&rest[..k]);
        let open = after.len() - item.len() + item.find('{').unwrap();
        let mut depth = 0usize;
        let mut end = after.len();
        for (i, c) in after[open..].char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = open + i + 1;
                        break;
                    }
                }
                _ => {}
            }
        }
        rest = &after[end..];
    }
    out.push_str(rest);
    out
}

/// Whether `c` can be part of an identifier.
pub fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// The identifier at the start of `s`.
pub fn ident(s: &str) -> &str {
    &s[..s.find(|c: char| !is_ident(c)).unwrap_or(s.len())]
}

/// Every `.rs` file under `dir`, sorted.
pub fn rust_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    fn walk(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, &mut out);
    out.sort();
    out
}

//! The spec as bytes, before it is text the grammar reads: the size limit,
//! a UTF-8 byte-order mark (accepted and skipped), invalid UTF-8 (located at
//! its first bad byte), and characters outside comments that are invisible
//! or look like ASCII but are not (named by code point, with the ASCII to
//! write instead).

use crate::MAX_SPEC_BYTES;
use crate::diag::{Code, Diagnostic, Span};

/// A UTF-8 byte-order mark, which some editors write first.
const BOM: &str = "\u{feff}";

/// The spec's text without a byte-order mark, or the diagnostic and the
/// text to show it against (the bytes decoded lossily: everything before
/// the first bad byte is exact, so the span is too).
pub fn decode(bytes: &[u8]) -> Result<&str, (Diagnostic, String)> {
    if bytes.len() > MAX_SPEC_BYTES {
        let d = Diagnostic::new(
            Code::Syntax,
            format!("the spec is more than {MAX_SPEC_BYTES} bytes; the limit is {MAX_SPEC_BYTES}"),
            Span::new(0, 0),
            "too long",
        )
        .hint("a spec is a few kilobytes; is this the right file?");
        return Err((d, String::new()));
    }
    match std::str::from_utf8(bytes) {
        Ok(text) => Ok(text.strip_prefix(BOM).unwrap_or(text)),
        Err(e) => {
            let at = e.valid_up_to();
            let bad = e.error_len().unwrap_or(bytes.len() - at);
            let shown = String::from_utf8_lossy(bytes).into_owned();
            let byte = bytes.get(at).copied().unwrap_or(0);
            let d = Diagnostic::new(
                Code::NotText,
                format!("the spec is not UTF-8 text: byte 0x{byte:02X} cannot start a character"),
                Span::new(at, at + bad.clamp(1, 3).min(shown.len() - at)),
                "not UTF-8",
            )
            .hint("save the file as UTF-8 (plain ASCII is UTF-8 too)");
            Err((d, shown))
        }
    }
}

/// What to write instead of a character that looks like ASCII or cannot
/// be seen, and its name.
fn look_alike(c: char) -> Option<(&'static str, &'static str)> {
    Some(match c {
        '\u{0}' => ("NUL", "remove it"),
        '\u{a0}' => ("no-break space", "use a plain space"),
        '\u{2002}'..='\u{200a}' | '\u{202f}' | '\u{205f}' | '\u{3000}' => {
            ("a typographic space", "use a plain space")
        }
        '\u{200b}'..='\u{200d}' | '\u{2060}' | '\u{feff}' => {
            ("an invisible character", "remove it")
        }
        '\u{2212}' => ("minus sign", "write `-`"),
        '\u{2010}'..='\u{2015}' => ("a dash", "write `-`"),
        '\u{2018}' | '\u{2019}' | '\u{201c}' | '\u{201d}' => ("a curly quote", "remove it"),
        '\u{d7}' | '\u{b7}' | '\u{2219}' | '\u{22c5}' => ("a multiplication sign", "write `*`"),
        '\u{f7}' | '\u{2215}' => ("a division sign", "write `/`"),
        '\u{ff08}' | '\u{ff09}' | '\u{ff3b}' | '\u{ff3d}' => {
            ("a full-width bracket", "write the ASCII bracket")
        }
        _ => return None,
    })
}

/// The first character outside comments that is a control character (other
/// than tab, carriage return and newline) or not ASCII (other than `≤` and
/// `≥`), as a diagnostic
/// that names it by code point. Comments (`#` to the end of the line) may
/// hold any text.
pub fn foreign_character(source: &str) -> Option<Diagnostic> {
    let mut in_comment = false;
    for (i, c) in source.char_indices() {
        match c {
            '\n' => in_comment = false,
            '#' => in_comment = true,
            _ if in_comment => {}
            '\t' | '\r' => {}
            // `≤` and `≥` are the comparisons they plainly are (the grammar's
            // `cmp`), not look-alikes.
            '\u{2264}' | '\u{2265}' => {}
            c if c.is_ascii() && !c.is_ascii_control() => {}
            c => {
                let code = format!("U+{:04X}", c as u32);
                let (name, fix) = look_alike(c).unwrap_or(if c.is_control() {
                    ("a control character", "remove it")
                } else {
                    ("not part of the language", "names and numbers are ASCII")
                });
                return Some(
                    Diagnostic::new(
                        Code::Character,
                        format!("{code} ({name}) cannot appear here"),
                        Span::new(i, i + c.len_utf8()),
                        code,
                    )
                    .hint(format!("{fix}; outside `#` comments a spec is ASCII")),
                );
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_byte_order_mark_is_skipped() {
        assert_eq!(decode("\u{feff}system s".as_bytes()).unwrap(), "system s");
        assert_eq!(decode(b"system s").unwrap(), "system s");
    }

    #[test]
    fn invalid_utf8_is_located_at_its_first_bad_byte() {
        let (d, shown) = decode(b"system s\nstates \xff\xfe x").unwrap_err();
        assert_eq!(d.code, Code::NotText);
        assert_eq!(d.labels[0].span.start, 16);
        assert!(d.message.contains("0xFF"), "{}", d.message);
        assert!(shown.starts_with("system s\nstates "));
    }

    #[test]
    fn look_alikes_are_named_but_comments_may_hold_anything() {
        let d = foreign_character("x \u{2212} 1 <= 0").unwrap();
        assert!(
            d.message.starts_with("U+2212 (minus sign)"),
            "{}",
            d.message
        );
        assert_eq!(d.labels[0].span, Span::new(2, 5));
        let d = foreign_character("a\u{a0}= 1").unwrap();
        assert!(d.message.contains("U+00A0 (no-break space)"));
        assert!(foreign_character("x = 1 # x̄ ≤ 1, − and all\ny = 2").is_none());
        assert!(foreign_character("-1 ≤ x ≤ 1\ny ≥ 0").is_none());
        assert!(
            foreign_character("x\u{0}")
                .unwrap()
                .message
                .contains("U+0000 (NUL)")
        );
    }
}

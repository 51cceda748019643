//! # mpcbf-dsl
//!
//! The `.mpcbf` spec language: a pest grammar, the syntax tree, validation
//! with diagnostics that carry stable codes and spans, and the typed,
//! serde-serializable [`Problem`] model that every later stage reads.
//!
//! The front end is two named passes, chained in [`compile`]:
//!
//! 1. [`parse`](parse::parse): text → [`ast::Spec`], or one syntax error;
//! 2. [`validate`](validate::validate): [`ast::Spec`] → [`Problem`], or every
//!    semantic error at once. Validation includes discretizing the model and
//!    solving for each fixed point's equilibrium input, because whether a
//!    point is an equilibrium is a property of the discretized model.
//!
//! ```
//! let spec = r#"
//! system scalar
//! states x
//! inputs u
//! dynamics discrete { A = [[0.9]], B = [[0.1]] }
//! safe_set { -1 <= x <= 1 }
//! input_constraints { -1 <= u <= 1 }
//! fixed_points { origin = [0] }
//! mpc { horizon = 5, goal = origin }
//! "#;
//! let problem = mpcbf_dsl::compile(spec, "scalar.mpcbf").unwrap();
//! assert_eq!(problem.safe_set.len(), 2);
//! assert_eq!(problem.fixed_points[0].input, vec![0.0]);
//! ```
#![deny(missing_docs)]

pub mod ast;
pub mod bounds;
pub mod diag;
pub mod display;
pub mod expr;
pub mod linalg;
pub mod naming;
pub mod parse;
pub mod poly;
pub mod problem;
pub mod sampling;
pub mod text;
pub mod validate;

pub use diag::{Code, Diagnostic, Diagnostics, Span};
pub use poly::{Monomial, Polynomial};
pub use problem::Problem;
pub use sampling::Sampling;

use sha2::{Digest, Sha256};

/// The largest spec accepted, in bytes. Real specs are a few kilobytes; the
/// limit bounds the work any input can cause.
pub const MAX_SPEC_BYTES: usize = 1 << 20;

/// The deepest nesting of brackets and parentheses accepted. Parsing and
/// evaluation recurse on nesting, so the limit keeps arbitrary input from
/// exhausting the stack.
pub const MAX_NESTING: usize = 32;

/// The longest run of unary signs, or chain of powers (`a^b^c…`), accepted
/// on one line, for the same reason as [`MAX_NESTING`].
pub const MAX_OPERATOR_RUN: usize = 32;

/// The most binary operators (`+ - * / ^`) one statement may chain: every
/// statement that fits in [`MAX_SPEC_BYTES`] (two bytes an operator at
/// least). Chains of `+ -` and `* /` are flat (`ast::ExprKind::Chain`) and
/// evaluated iteratively, so their length costs no recursion, and the
/// spec's size bounds the work; `^` is bounded by [`MAX_OPERATOR_RUN`].
pub const MAX_STATEMENT_OPERATORS: usize = MAX_SPEC_BYTES / 2;

/// SHA-256 of the spec bytes in lowercase hex: the identity of a spec in
/// certificates and generated headers.
pub fn spec_hash(source: &str) -> String {
    let digest = Sha256::digest(source.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Parses and validates a spec. `file` names it in diagnostics.
pub fn compile(source: &str, file: &str) -> Result<Problem, Diagnostics> {
    compile_text(source, file)
}

/// [`compile`] for the bytes of a file: a spec larger than
/// [`MAX_SPEC_BYTES`], or one that is not UTF-8 (located at its first bad
/// byte), is a diagnostic too; a UTF-8 byte-order mark is skipped.
pub fn compile_bytes(bytes: &[u8], file: &str) -> Result<Problem, Diagnostics> {
    match text::decode(bytes) {
        Ok(source) => compile_text(source, file),
        Err((d, shown)) => Err(Diagnostics {
            file: file.to_string(),
            source: shown,
            errors: vec![d],
        }),
    }
}

fn compile_text(source: &str, file: &str) -> Result<Problem, Diagnostics> {
    let source = source.strip_prefix('\u{feff}').unwrap_or(source);
    let fail = |errors: Vec<Diagnostic>| Diagnostics {
        file: file.to_string(),
        source: source.to_string(),
        errors,
    };
    precheck(source).map_err(|d| fail(vec![d]))?;
    let spec = parse::parse(source).map_err(|d| fail(vec![d]))?;
    let mut problem = validate::validate(&spec, source, spec_hash(source)).map_err(fail)?;
    problem.source.file = file.to_string();
    Ok(problem)
}

/// Rejects input whose size or nesting could make the recursive parser work
/// without bound, before the parser sees it.
fn precheck(source: &str) -> Result<(), Diagnostic> {
    if source.len() > MAX_SPEC_BYTES {
        return Err(Diagnostic::new(
            Code::Syntax,
            format!(
                "the spec is {} bytes; the limit is {MAX_SPEC_BYTES}",
                source.len()
            ),
            Span::new(0, 0),
            "too large",
        ));
    }
    if let Some(d) = text::foreign_character(source) {
        return Err(d);
    }
    let mut depth = 0usize;
    let mut run = 0usize;
    let mut pows = 0usize;
    let mut in_comment = false;
    let mut prev = '\n';
    // Operators in the current statement, which continues over a line
    // break inside brackets or after an operator, as in the grammar.
    let mut statement_ops = 0usize;
    let mut last = '\n';
    for (i, c) in source.char_indices() {
        if c == '\n' {
            in_comment = false;
            pows = 0;
            run = 0;
            if depth == 0 && !matches!(last, '+' | '-' | '*' | '/' | '^' | '=' | '<' | '>' | ',') {
                statement_ops = 0;
            }
        }
        if in_comment {
            continue;
        }
        if c == '#' || (c == '/' && prev == '/') {
            in_comment = true;
            continue;
        }
        prev = c;
        if !c.is_whitespace() {
            last = c;
        }
        if matches!(c, '+' | '-' | '*' | '/' | '^') {
            statement_ops += 1;
            if statement_ops > MAX_STATEMENT_OPERATORS {
                return Err(Diagnostic::new(
                    Code::Syntax,
                    "this statement is too long",
                    Span::new(i, i + 1),
                    format!("more than {MAX_STATEMENT_OPERATORS} operators"),
                ));
            }
        }
        match c {
            '(' | '[' => {
                depth += 1;
                if depth > MAX_NESTING {
                    return Err(Diagnostic::new(
                        Code::Syntax,
                        "brackets are nested too deeply",
                        Span::new(i, i + 1),
                        format!("deeper than {MAX_NESTING}"),
                    ));
                }
            }
            ')' | ']' => depth = depth.saturating_sub(1),
            '^' => pows += 1,
            // A chain of powers (`a^b^c`, which the parser recurses on)
            // ends at a binary operator or separator outside brackets, so
            // a long sum of terms with powers is not a chain. `-` may be
            // unary inside a chain (`x^-y^-z`) and does not end one; inside
            // brackets nothing does, which only counts more.
            '+' | '*' | '/' | ',' | '=' | '<' | '>' | '≤' | '≥' if depth == 0 => {
                pows = 0;
                run = if c == '+' { run + 1 } else { 0 };
            }
            '-' | '+' => run += 1,
            ' ' | '\t' => {}
            _ => run = 0,
        }
        if run > MAX_OPERATOR_RUN || pows > MAX_OPERATOR_RUN {
            return Err(Diagnostic::new(
                Code::Syntax,
                "too many operators in a row",
                Span::new(i, i + 1),
                format!("more than {MAX_OPERATOR_RUN}"),
            ));
        }
    }
    Ok(())
}

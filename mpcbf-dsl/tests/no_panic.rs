//! Arbitrary input never panics the parser or the validator: it is either
//! accepted or rejected with diagnostics whose spans lie inside the input.

use proptest::prelude::*;

const SEED: &str = include_str!("../../specs/linear2d.mpcbf");
const DOUBLE: &str = include_str!("../../specs/double_integrator.mpcbf");

/// Fragments that make mutations land on interesting syntax.
const TOKENS: &[&str] = &[
    "[",
    "]",
    "(",
    ")",
    "{",
    "}",
    ",",
    ";",
    "\n",
    "=",
    "<=",
    ">=",
    "<",
    "^",
    "-",
    "+",
    "*",
    "/",
    "1e400",
    "0",
    "-0",
    "1e-300",
    "x",
    "y",
    "u",
    "pi",
    "sqrt(",
    "diag(",
    "#",
    "//",
    "states",
    "inputs",
    "mpc",
    "safe_set",
    "fixed_points",
    "const",
    "dynamics",
    "discretization",
    "scenario",
    "≤",
    "é",
    "\\",
    "'",
    "NaN",
    "inf",
];

fn check(source: &str) {
    match mpcbf_dsl::compile(source, "fuzz.mpcbf") {
        Ok(p) => {
            // An accepted spec is internally consistent.
            assert_eq!(p.discrete.a.nrows(), p.n());
            assert_eq!(p.discrete.b.ncols(), p.m());
            assert!(p.fixed_points.iter().all(|f| p.safe_margin(&f.state) > 0.0));
        }
        Err(d) => {
            assert!(!d.errors.is_empty());
            for e in &d.errors {
                assert!(
                    e.span().start <= e.span().end && e.span().end <= source.len(),
                    "span out of range: {e:?}"
                );
            }
            // Rendering never panics either.
            let _ = d.render_plain();
        }
    }
}

/// Applies a list of edits (position, deletion length, inserted token) to a
/// valid spec, keeping char boundaries.
fn mutate(seed: &str, edits: &[(usize, usize, usize)]) -> String {
    let mut s = seed.to_string();
    for &(pos, del, tok) in edits {
        let mut at = pos % (s.len() + 1);
        while !s.is_char_boundary(at) {
            at -= 1;
        }
        let mut end = (at + del % 8).min(s.len());
        while !s.is_char_boundary(end) {
            end += 1;
        }
        s.replace_range(at..end, TOKENS[tok % TOKENS.len()]);
    }
    s
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(s in "\\PC{0,400}") {
        check(&s);
    }

    #[test]
    fn token_soup_never_panics(toks in prop::collection::vec(0usize..TOKENS.len(), 0..120)) {
        let s: String = toks.iter().map(|&t| TOKENS[t]).collect::<Vec<_>>().join(" ");
        check(&s);
    }

    #[test]
    fn mutated_specs_never_panic(edits in prop::collection::vec((0usize..4000, 0usize..8, 0usize..64), 1..6), which in 0usize..2) {
        let seed = if which == 0 { SEED } else { DOUBLE };
        check(&mutate(seed, &edits));
    }
}

#[test]
fn deep_nesting_is_rejected_not_overflowed() {
    for s in [
        "(".repeat(100_000),
        "[".repeat(100_000),
        "-".repeat(100_000),
        "x^".repeat(50_000),
    ] {
        let src = format!("system s\nconst c = {s}1\n");
        let err = mpcbf_dsl::compile(&src, "deep.mpcbf").unwrap_err();
        assert_eq!(err.codes(), vec![mpcbf_dsl::Code::Syntax]);
    }
}

//! Arbitrary input never panics the parser or the validator, and never
//! hangs: it is either accepted or rejected with diagnostics whose spans lie
//! inside the input, within a time bound.
//!
//! Each property runs `MPCBF_FUZZ_CASES` cases (default 2000, what CI
//! runs) from a fixed seed (`MPCBF_FUZZ_SEED` sets another, or `random`).
//! The documented long run, over a million inputs, is in docs/fuzzing.md. `tests/corpus/` is the regression corpus: inputs that
//! once mattered, replayed on every test run.

use proptest::prelude::*;
use proptest::test_runner::RngSeed;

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

/// The most time one input may take, even in an unoptimized build on a busy
/// machine; a typical input takes microseconds.
const TIME_BOUND: std::time::Duration = std::time::Duration::from_secs(2);

/// How long the watchdog waits before it calls an input a hang.
const WATCHDOG: std::time::Duration = std::time::Duration::from_secs(30);

/// `MPCBF_FUZZ_CASES` cases per property (default 2000) from the seed
/// `MPCBF_FUZZ_SEED` (a number, or `random`; default a fixed one, so that a
/// run on CI is the same run as on the machine that submitted it).
fn config() -> ProptestConfig {
    let cases = std::env::var("MPCBF_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    let rng_seed = match std::env::var("MPCBF_FUZZ_SEED").as_deref() {
        Ok("random") => RngSeed::Random,
        Ok(v) => RngSeed::Fixed(v.parse().expect("MPCBF_FUZZ_SEED is a number or `random`")),
        Err(_) => RngSeed::Fixed(0x6d70_6362_6600),
    };
    ProptestConfig {
        cases,
        rng_seed,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

fn check(source: &str) {
    // An input that never returns would hang the run with no word of which
    // input it was: a watchdog names it and fails the test binary instead.
    let (done, finished) = std::sync::mpsc::channel::<()>();
    let input = source.to_string();
    std::thread::spawn(move || {
        if let Err(std::sync::mpsc::RecvTimeoutError::Timeout) = finished.recv_timeout(WATCHDOG) {
            eprintln!("an input did not return within {WATCHDOG:?}: {input:?}");
            std::process::exit(101);
        }
    });
    let _done = done;
    let t = std::time::Instant::now();
    let result = mpcbf_dsl::compile(source, "fuzz.mpcbf");
    let took = t.elapsed();
    assert!(took <= TIME_BOUND, "an input took {took:?}: {source:?}");
    match result {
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
    #![proptest_config(config())]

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

/// A near-valid spec: the grammar's sections with random dimensions,
/// numbers, polynomials (up to the expansion limits) and names, so that the
/// validator's passes, not only the parser, see the input.
fn near_valid(n: usize, m: usize, nums: &[f64], degs: &[u32], names: &[usize]) -> String {
    let name = |i: usize| ["x", "y", "z", "v", "w", "q", "u", "pi", "s"][i % 9];
    let num = |i: usize| nums[i % nums.len()];
    let states: Vec<String> = (0..n)
        .map(|i| format!("{}{i}", name(names[i % names.len()])))
        .collect();
    let inputs: Vec<String> = (0..m).map(|i| format!("u{i}")).collect();
    let mat = |r: usize, c: usize, off: usize| {
        let rows: Vec<String> = (0..r)
            .map(|i| {
                format!(
                    "[{}]",
                    (0..c)
                        .map(|j| format!("{}", num(off + i * c + j)))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })
            .collect();
        format!("[{}]", rows.join(", "))
    };
    let poly = |k: usize| {
        let d = degs[k % degs.len()];
        let terms: Vec<String> = states
            .iter()
            .take(3)
            .map(|s| format!("{} * {s}", num(k + 7)))
            .collect();
        format!("({})^{d} <= {}", terms.join(" + "), num(k + 3).abs() + 1.0)
    };
    format!(
        "system fuzz\nstates {}\ninputs {}\ndynamics continuous {{\n A = {}\n B = {}\n}}\n\
         discretization {{ method = zoh, dt = {} }}\nsafe_set {{\n {}\n {}\n}}\n\
         input_constraints {{ {} }}\nfixed_points {{ origin = [{}] }}\n\
         mpc {{ horizon = {}, goal = origin }}\nscenario a {{ x0 = [{}], steps = {} }}\n",
        states.join(", "),
        inputs.join(", "),
        mat(n, n, 0),
        mat(n, m, 50),
        num(90).abs() * 0.1,
        poly(1),
        poly(2),
        inputs
            .iter()
            .map(|u| format!("-1 <= {u} <= 1"))
            .collect::<Vec<_>>()
            .join("\n "),
        vec!["0"; n].join(", "),
        (num(91).abs() as usize) % 60,
        (0..n)
            .map(|i| format!("{}", num(100 + i) * 0.1))
            .collect::<Vec<_>>()
            .join(", "),
        (num(92).abs() as usize) % 500,
    )
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn near_valid_specs_never_panic(
        n in 1usize..13,
        m in 1usize..5,
        nums in prop::collection::vec(prop_oneof![-10.0..10.0f64, Just(0.0), Just(1e308), Just(-1e-320), Just(f64::MAX)], 1..120),
        degs in prop::collection::vec(0u32..12, 1..4),
        names in prop::collection::vec(0usize..9, 1..13),
    ) {
        check(&near_valid(n, m, &nums, &degs, &names));
    }
}

/// The regression corpus in `tests/corpus/`: every file is checked like a
/// fuzz input (no panic, bounded time, spans inside the input).
#[test]
fn corpus_inputs_never_panic() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let bytes = std::fs::read(&path).unwrap();
        // Not every entry is UTF-8: the CLI refuses such files before
        // parsing, and the parser is checked on their lossy decoding too.
        check(&String::from_utf8_lossy(&bytes));
        n += 1;
    }
    assert!(n >= 10, "the corpus has only {n} entries");
}

#[test]
fn deep_nesting_is_rejected_not_overflowed() {
    for s in [
        "(".repeat(100_000),
        "[".repeat(100_000),
        "-".repeat(100_000),
        "x^".repeat(50_000),
        // Chains of powers that a sum's reset must not cut: through a
        // unary minus, parentheses and an operator inside them.
        "x^-".repeat(50_000),
        "(x)^".repeat(50_000),
        "x^(1+1)^".repeat(20_000),
    ] {
        let src = format!("system plant\nconst c = {s}1\n");
        let err = mpcbf_dsl::compile(&src, "deep.mpcbf").unwrap_err();
        assert_eq!(err.codes(), vec![mpcbf_dsl::Code::Syntax]);
    }
    // A chain of 20 000 sums once overflowed the stack (found by the
    // corpus). Chains are flat now, so such a sum, on one line or many, and
    // one that fills the size limit parse and evaluate in this test
    // thread's small stack; the spec fails later, for its missing
    // sections, not for its length.
    let fill = (mpcbf_dsl::MAX_SPEC_BYTES - 64) / 2;
    for (n, sep) in [(20_000, " + "), (20_000, " +\n"), (fill, "+")] {
        let src = format!("system plant\nconst c = {}\n", vec!["1"; n].join(sep));
        assert!(src.len() <= mpcbf_dsl::MAX_SPEC_BYTES);
        let err = mpcbf_dsl::compile(&src, "long.mpcbf").unwrap_err();
        assert!(
            !err.codes().contains(&mpcbf_dsl::Code::Syntax),
            "{n}: {err}"
        );
        assert!(
            !err.codes().contains(&mpcbf_dsl::Code::NonFinite),
            "{n}: {err}"
        );
    }
}

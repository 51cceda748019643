//! Every spec that `check` accepts generates a crate that compiles: random
//! valid names (keywords, digits, underscores, capitals) and shapes (1–3
//! states, 1–2 inputs, horizons 1–12), each checked, generated and built
//! offline with warnings denied. A few cases per run;
//! `MPCBF_CRATE_CASES=N` runs N (each costs a synthesis and a build of a
//! small crate).

mod common;
use common::{build_offline, mpcbf_gen, root};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Names a spec may well use that are Rust keywords or otherwise tricky in
/// generated code.
const TRICKY: [&str; 12] = [
    "type", "fn", "loop", "match", "impl", "struct", "mod", "crate", "Self_", "ok", "err", "x1_",
];

fn name(rng: &mut ChaCha8Rng) -> String {
    if rng.random_bool(0.4) {
        return TRICKY[rng.random_range(0..TRICKY.len())].to_string();
    }
    let first = b"abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ_";
    let rest = b"abcdefghijklmnopqrstuvwxyz0123456789_";
    let mut s = String::new();
    s.push(first[rng.random_range(0..first.len())] as char);
    for _ in 0..rng.random_range(0..8) {
        s.push(rest[rng.random_range(0..rest.len())] as char);
    }
    s
}

/// A random, usually valid spec: stable diagonal dynamics, a box safe set,
/// input bounds and the origin as the fixed point and goal.
fn spec(rng: &mut ChaCha8Rng) -> String {
    let (n, m) = (rng.random_range(1..=3), rng.random_range(1..=2));
    let mut names: Vec<String> = Vec::new();
    while names.len() < n + m {
        let c = name(rng);
        if !names.contains(&c) {
            names.push(c);
        }
    }
    let (states, inputs) = names.split_at(n);
    let a: Vec<String> = (0..n)
        .map(|i| {
            let row: Vec<String> = (0..n)
                .map(|j| {
                    if i == j {
                        format!("{:.3}", rng.random_range(0.5..0.95))
                    } else {
                        "0".into()
                    }
                })
                .collect();
            format!("[{}]", row.join(", "))
        })
        .collect();
    let b: Vec<String> = (0..n)
        .map(|_| {
            let row: Vec<String> = (0..m)
                .map(|_| format!("{:.3}", rng.random_range(-1.0..1.0)))
                .collect();
            format!("[{}]", row.join(", "))
        })
        .collect();
    let safe: Vec<String> = states
        .iter()
        .map(|s| format!("    -2 <= {s} <= 2"))
        .collect();
    let bounds: Vec<String> = inputs
        .iter()
        .map(|u| format!("    -1 <= {u} <= 1"))
        .collect();
    format!(
        "system {}\nstates {}\ninputs {}\n\ndynamics discrete {{\n    A = [{}]\n    B = [{}]\n}}\n\n\
         safe_set {{\n{}\n}}\n\ninput_constraints {{\n{}\n}}\n\nfixed_points {{\n    {} = [{}]\n}}\n\n\
         mpc {{ horizon = {}, goal = {} }}\n",
        name(rng),
        states.join(", "),
        inputs.join(", "),
        a.join(", "),
        b.join(", "),
        safe.join("\n"),
        bounds.join("\n"),
        name(rng),
        vec!["0"; n].join(", "),
        rng.random_range(1..=12),
        "GOAL_NAME",
    )
}

#[test]
fn every_accepted_spec_generates_a_crate_that_compiles() {
    let cases: usize = std::env::var("MPCBF_CRATE_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let base = root().join("target").join("test-generated");
    let runtime = root().join("mpcbf-runtime");
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_c4a7);
    let (mut built, mut tried) = (0, 0);
    while built < cases {
        tried += 1;
        assert!(
            tried < 50 * cases,
            "too few accepted specs: {built} of {tried}"
        );
        let mut text = spec(&mut rng);
        // The goal is the fixed point, whatever it was called.
        let fp = text
            .lines()
            .skip_while(|l| !l.starts_with("fixed_points"))
            .nth(1)
            .and_then(|l| l.split('=').next())
            .map(|s| s.trim().to_string())
            .unwrap_or_default();
        text = text.replace("GOAL_NAME", &fp);
        let dir = base.join(format!("prop-{built}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("spec.mpcbf");
        std::fs::write(&path, &text).unwrap();
        let path_s = path.to_string_lossy().to_string();
        if !mpcbf_gen(&["check", &path_s]).status.success() {
            continue;
        }
        let out_dir = dir.join("crate");
        let out = mpcbf_gen(&[
            &path_s,
            "-o",
            &out_dir.to_string_lossy(),
            "--runtime",
            &runtime.to_string_lossy(),
        ]);
        assert!(
            out.status.success(),
            "an accepted spec did not generate:\n{text}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let build = build_offline(&out_dir, &base.join("target"));
        assert!(
            build.status.success(),
            "an accepted spec's crate does not build:\n{text}\n{}",
            String::from_utf8_lossy(&build.stderr)
        );
        built += 1;
    }
}

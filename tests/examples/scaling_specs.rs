//! Writes the specs of the scaling benchmark (docs/runtime.md, "Scaling"):
//! chains of `k` double integrators (`nx = 2k`, `nu = k`) for
//! `k ∈ {1, 2, 4, 6, 8}`, each with horizons `N ∈ {10, 20, 40}`, into
//! `tests/scaling/`.
//!
//! ```text
//! cargo run -p mpcbf-tests --example scaling_specs
//! for f in tests/scaling/*.mpcbf; do cargo run -q --release -p mpcbf-cli -- synth --write "$f"; done
//! ```
//!
//! The second line writes each spec's certificate beside it; both are
//! committed, so the benchmark's build only verifies them. Every chain has
//! the same shape of problem, so that only its size changes: a box on
//! positions and velocities, an input box, three rest points on the
//! diagonal (the goal `right`, `home` and `left`) and a start beyond `left`.

use std::fmt::Write as _;

/// The chains' lengths and horizons.
pub const CHAINS: [usize; 5] = [1, 2, 4, 6, 8];
/// The horizons.
pub const HORIZONS: [usize; 3] = [10, 20, 40];

fn spec(k: usize, n: usize) -> String {
    let nx = 2 * k;
    let names = |prefix: &str| {
        (1..=k)
            .map(|i| format!("{prefix}{i}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let matrix = |rows: usize, cols: usize, one: &dyn Fn(usize, usize) -> bool| {
        let rows: Vec<String> = (0..rows)
            .map(|i| {
                let row: Vec<&str> = (0..cols)
                    .map(|j| if one(i, j) { "1" } else { "0" })
                    .collect();
                format!("[{}]", row.join(", "))
            })
            .collect();
        format!("[{}]", rows.join(",\n         "))
    };
    let point = |p: f64| {
        let mut v = vec![format!("{p}"); k];
        v.extend(std::iter::repeat_n("0".to_string(), k));
        format!("[{}]", v.join(", "))
    };
    let diag = |a: &str, b: &str| {
        let mut v = vec![a; k];
        v.extend(std::iter::repeat_n(b, k));
        format!("diag({})", v.join(", "))
    };
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Scaling benchmark: a chain of {k} double integrator(s), {nx} states, horizon {n}.\n\
         # Written by `cargo run -p mpcbf-tests --example scaling_specs`; do not edit.\n"
    );
    let _ = writeln!(s, "system chain{k}_n{n}\n");
    let _ = writeln!(s, "states {}, {}", names("p"), names("v"));
    let _ = writeln!(s, "inputs {}\n", names("a"));
    let _ = writeln!(s, "dynamics continuous {{");
    let _ = writeln!(s, "    A = {}", matrix(nx, nx, &|i, j| i < k && j == k + i));
    let _ = writeln!(s, "    B = {}", matrix(nx, k, &|i, j| i >= k && j == i - k));
    let _ = writeln!(s, "}}\n");
    let _ = writeln!(s, "discretization {{ method = zoh, dt = 0.1 }}\n");
    let _ = writeln!(s, "safe_set {{");
    for i in 1..=k {
        let _ = writeln!(s, "    -2 <= p{i} <= 2");
    }
    for i in 1..=k {
        let _ = writeln!(s, "    -1 <= v{i} <= 1");
    }
    let _ = writeln!(s, "}}\n");
    let _ = writeln!(s, "input_constraints {{");
    for i in 1..=k {
        let _ = writeln!(s, "    -1 <= a{i} <= 1");
    }
    let _ = writeln!(s, "}}\n");
    let _ = writeln!(s, "fixed_points {{");
    let _ = writeln!(s, "    left  = {}", point(-0.6));
    let _ = writeln!(s, "    home  = {}", point(0.0));
    let _ = writeln!(s, "    right = {}", point(0.6));
    let _ = writeln!(s, "}}\n");
    let _ = writeln!(s, "mpc {{");
    let _ = writeln!(s, "    horizon         = {n}");
    let _ = writeln!(s, "    goal            = right");
    let _ = writeln!(s, "    state_weight    = {}", diag("10", "1"));
    let _ = writeln!(s, "    input_weight    = 0.1");
    let _ = writeln!(s, "    rate_weight     = 0");
    let _ = writeln!(s, "    terminal_weight = {}", diag("100", "10"));
    let _ = writeln!(s, "    modes           = [controller]");
    let _ = writeln!(s, "}}\n");
    let _ = writeln!(s, "scenario across {{ x0 = {}, steps = 100 }}", point(-0.8));
    s
}

fn main() {
    let dir = mpcbf_tests::root().join("tests/scaling");
    std::fs::create_dir_all(&dir).expect("tests/scaling can be created");
    for k in CHAINS {
        for n in HORIZONS {
            let path = dir.join(format!("chain{k}_n{n}.mpcbf"));
            std::fs::write(&path, spec(k, n)).expect("the spec can be written");
            println!("{}", path.display());
        }
    }
}

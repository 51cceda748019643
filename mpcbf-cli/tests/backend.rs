//! No panic past `check`: random *valid* specs (continuous point masses
//! and first-order plants, dt over five decades, random weights, bounds,
//! an optional obstacle, an optional disturbance box, optional automatic
//! islands) go through `synth`, crate generation, `simulate` and `budget`,
//! and every command ends in success or a reported error (exit 1 or 2),
//! never a panic (exit 101); when synthesis fails, every command that
//! synthesizes says so with a coded diagnostic (`E1001`–`E1007`). A few cases per run; `MPCBF_BACKEND_CASES=N`
//! runs N (each costs a synthesis, and auto islands several).

mod common;
use common::{mpcbf_gen, root};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random spec that `check` usually accepts.
fn spec(rng: &mut ChaCha8Rng) -> String {
    let dt = 10f64.powf(rng.random_range(-3.0..2.0));
    let point_mass = rng.random_bool(0.5);
    let wall = rng.random_range(0.5..3.0);
    let obstacle = rng.random_bool(0.4);
    let disturbance = !obstacle && rng.random_bool(0.3);
    let auto = point_mass && rng.random_bool(0.4);
    let (states, dynamics, safe, fixed) = if point_mass {
        (
            "p, v",
            "A = [[0, 1], [0, 0]]\n    B = [[0], [1]]".to_string(),
            format!(
                "    -{wall:.3} <= p <= {wall:.3}\n    -1 <= v <= 1{}",
                if obstacle {
                    format!("\n    (p - {:.3})^2 + v^2 >= 0.01", wall * 0.5)
                } else {
                    String::new()
                }
            ),
            format!(
                "    home = [0, 0]{}",
                if auto {
                    format!(
                        "\n    auto = spacing({:.3})",
                        wall * rng.random_range(0.4..1.2)
                    )
                } else {
                    String::new()
                }
            ),
        )
    } else {
        let a = -rng.random_range(0.1..5.0);
        (
            "x, y",
            format!(
                "A = [[{a:.3}, {:.3}], [0, {:.3}]]\n    B = [[1], [{:.3}]]",
                rng.random_range(-1.0..1.0),
                -rng.random_range(0.1..3.0),
                rng.random_range(-1.0..1.0)
            ),
            format!("    -{wall:.3} <= x <= {wall:.3}\n    -{wall:.3} <= y <= {wall:.3}"),
            "    home = [0, 0]".to_string(),
        )
    };
    let first = states.split(',').next().unwrap_or("p");
    let dist = if disturbance {
        format!(
            "disturbance {{\n    -{d:.4} <= {first} <= {d:.4}\n}}\n\n",
            d = 10f64.powf(rng.random_range(-4.0..-1.0))
        )
    } else {
        String::new()
    };
    format!(
        "system plant\nstates {states}\ninputs u\n\ndynamics continuous {{\n    {dynamics}\n}}\n\n\
         discretization {{ method = zoh, dt = {dt:.6} }}\n\nsafe_set {{\n{safe}\n}}\n\n\
         input_constraints {{\n    -{u:.3} <= u <= {u:.3}\n}}\n\n{dist}fixed_points {{\n{fixed}\n}}\n\n\
         mpc {{\n    horizon = {h}\n    goal = home\n    state_weight = diag({q1:.3}, {q2:.3})\n    input_weight = {r:.3}\n}}\n",
        u = rng.random_range(0.2..3.0),
        h = rng.random_range(2..=12),
        q1 = rng.random_range(0.1..10.0),
        q2 = rng.random_range(0.1..10.0),
        r = rng.random_range(0.01..1.0),
    )
}

#[test]
fn no_command_panics_on_a_spec_check_accepts() {
    let cases: usize = std::env::var("MPCBF_BACKEND_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let base = root().join("target").join("test-backend");
    let mut rng = ChaCha8Rng::seed_from_u64(0x0bac_ce55);
    let (mut accepted, mut tried) = (0, 0);
    // Per command, how many ended in success; synthesis failures by code.
    let mut succeeded = [0usize; 4];
    let mut codes = std::collections::BTreeMap::new();
    while accepted < cases {
        tried += 1;
        assert!(
            tried < 50 * cases,
            "too few accepted specs: {accepted} of {tried}"
        );
        let text = spec(&mut rng);
        let dir = base.join(format!("case-{tried}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("plant.mpcbf");
        std::fs::write(&path, &text).unwrap();
        let p = path.to_string_lossy().to_string();
        if !mpcbf_gen(&["check", &p]).status.success() {
            continue;
        }
        accepted += 1;
        let out_dir = dir.join("crate").to_string_lossy().to_string();
        let mut synth_failed = false;
        for (slot, args) in [
            vec!["synth", p.as_str()],
            vec![
                p.as_str(),
                "-o",
                out_dir.as_str(),
                "--runtime",
                "path:../rt",
            ],
            vec!["simulate", p.as_str(), "--steps", "15", "--json"],
            vec!["budget", p.as_str()],
        ]
        .into_iter()
        .enumerate()
        {
            let out = mpcbf_gen(&args);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(
                matches!(out.status.code(), Some(0..=2)) && !stderr.contains("panicked"),
                "`mpcbf-gen {}` ended with {:?} on an accepted spec:\n{text}\n{stderr}",
                args.join(" "),
                out.status.code()
            );
            succeeded[slot] += usize::from(out.status.success());
            // A spec `check` accepted that synthesis cannot serve fails
            // with a coded diagnostic, in every command that synthesizes.
            if slot == 0 {
                synth_failed = !out.status.success();
            }
            if !out.status.success() && synth_failed {
                let code = diagnostic_code(&stderr).unwrap_or_else(|| {
                    panic!(
                        "`mpcbf-gen {}` failed without a coded diagnostic:\n{text}\n{stderr}",
                        args.join(" ")
                    )
                });
                if slot == 0 {
                    *codes.entry(code).or_insert(0usize) += 1;
                }
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    eprintln!(
        "{accepted} accepted specs of {tried}; succeeded: synth {}, generate {}, simulate {}, budget {}; synth failures {codes:?}",
        succeeded[0], succeeded[1], succeeded[2], succeeded[3]
    );
    // The cases must reach the back end, not only fail before it.
    assert!(succeeded[1] > 0, "no accepted spec generated a crate");
}

/// The first diagnostic code (`E` and four digits) in a command's output.
fn diagnostic_code(stderr: &str) -> Option<String> {
    let b = stderr.as_bytes();
    (0..b.len().saturating_sub(4)).find_map(|i| {
        let code = &b[i..i + 5];
        let word_start = i == 0 || !b[i - 1].is_ascii_alphanumeric();
        (word_start && code[0] == b'E' && code[1..].iter().all(u8::is_ascii_digit))
            .then(|| String::from_utf8_lossy(code).into_owned())
    })
}

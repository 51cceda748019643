//! `auto` fixed points of polynomial dynamics (`mpcbf_dsl`'s
//! `validate::auto_poly`): placed on the curved equilibrium manifold by
//! Newton's method, deterministic, the points without an equilibrium or an
//! admissible input reported, and synthesized like named ones, each set
//! with its contraction claim.

use mpcbf_dsl::Problem;

/// The unstable plant of the arrival issue, `x1' = x1 + u`,
/// `x2' = −x1 + x2/2 + x2³` (Euler, dt = 0.01), whose equilibria are
/// `x1 = x2/2 + x2³`, `u = −x1`.
const UNSTABLE: &str = r#"
system unstable_poly
states x1, x2
inputs u
dynamics polynomial continuous {
    x1' = x1 + u
    x2' = -x1 + 0.5 * x2 + x2^3
}
discretization { method = euler, dt = 0.01 }
safe_set {
    -0.4 <= x1 <= 0.4
    -0.5 <= x2 <= 0.5
    x1 <= 0.5 * x2 + x2^3 + 0.05
}
input_constraints { -1 <= u <= 1 }
fixed_points {
    origin = [0, 0]
    auto   = spacing(0.06)
}
mpc {
    horizon         = 10
    goal            = origin
    state_weight    = 1
    input_weight    = 0.1
    terminal_weight = 10
}
scenario start { x0 = [-0.2, -0.25], steps = 200 }
"#;

fn compile(text: &str) -> Problem {
    mpcbf_dsl::compile(text, "auto_polynomial.mpcbf").unwrap_or_else(|d| panic!("{d:?}"))
}

/// `‖f_d(x̄) + g_d(x̄)ū − x̄‖∞`.
fn residual(p: &Problem, x: &[f64], u: &[f64]) -> f64 {
    let next = p.polynomial.as_ref().unwrap().discrete.eval(x, u);
    next.iter()
        .zip(x)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

#[test]
fn auto_points_lie_on_the_curved_manifold() {
    let p = compile(UNSTABLE);
    let auto: Vec<_> = p.fixed_points.iter().filter(|f| f.auto).collect();
    // The manifold's tangent at the origin is (1, 2) in (x1, x2): the grid
    // runs over x2, 0.06 apart through `origin` (which leaves that point
    // out), at least half a spacing inside [−0.5, 0.5]: k·0.06 for
    // k = −7 … 7 but 0, 14 points.
    assert_eq!(auto.len(), 14, "{:?}", p.fixed_points);
    assert!(p.auto_skipped.is_empty(), "{:?}", p.auto_skipped);
    for f in &auto {
        let (x1, x2) = (f.state[0], f.state[1]);
        let k = (x2 / 0.06).round();
        assert!(
            k != 0.0 && k.abs() <= 7.0 && (x2 - k * 0.06).abs() <= 1e-12,
            "{}: {x2}",
            f.name
        );
        // Newton stops at 1e-13 relative; the input is solved again by the
        // validator's least squares.
        assert!(
            residual(&p, &f.state, &f.input) <= 1e-12,
            "{}: {f:?}",
            f.name
        );
        assert!((x1 - (0.5 * x2 + x2.powi(3))).abs() <= 1e-10, "{}", f.name);
        assert!((f.input[0] + x1).abs() <= 1e-10, "{}", f.name);
    }
    // Deterministic: the same points, to the bit.
    assert_eq!(compile(UNSTABLE).fixed_points, p.fixed_points);
}

/// `x1' = u`, `x2' = x1 − x2²`: equilibria `x1 = x2²`, `u = 0`, a fold at
/// the origin. Solved outward from the named point (1, 1) over `x1`, the
/// grid points with `x1 < 0` have no equilibrium and are reported.
#[test]
fn points_without_an_equilibrium_are_reported() {
    let text = r#"
system fold
states x1, x2
inputs u
dynamics polynomial continuous {
    x1' = u
    x2' = x1 - x2^2
}
discretization { method = euler, dt = 0.05 }
safe_set {
    -1.2 <= x1 <= 1.2
    -2 <= x2 <= 2
}
input_constraints { -1 <= u <= 1 }
fixed_points {
    base = [1, 1]
    auto = spacing(0.4)
}
mpc {
    horizon      = 10
    goal         = base
    state_weight = 1
    input_weight = 0.1
}
scenario start { x0 = [1, 1], steps = 10 }
"#;
    let p = compile(text);
    let auto: Vec<_> = p.fixed_points.iter().filter(|f| f.auto).collect();
    assert!(!auto.is_empty() && !p.auto_skipped.is_empty(), "{p:?}");
    for f in &auto {
        assert!(f.state[0] > 0.0, "{}: only x1 > 0 has equilibria", f.name);
        assert!((f.state[0] - f.state[1].powi(2)).abs() <= 1e-10, "{f:?}");
    }
    // The grid runs up `x1`: every point left out lies below every point
    // kept, on the side of the fold without equilibria (or at the fold).
    let index = |name: &str| -> usize { name.trim_start_matches("auto_").parse().unwrap() };
    let lowest_kept = auto.iter().map(|f| index(&f.name)).min().unwrap();
    for (name, why) in &p.auto_skipped {
        assert!(index(name) < lowest_kept, "{name} was left out: {why}");
        assert!(
            why.contains("Newton") || why.contains("singular") || why.contains("admissible"),
            "{name}: {why}"
        );
    }
}

#[test]
fn polynomial_auto_islands_synthesize_with_contraction() {
    let p = compile(UNSTABLE);
    let (v, _) = mpcbf_codegen::certify::synth::synthesize(&p, &Default::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let cert = v.get();
    // One boundary point may not verify; it is dropped, not fatal.
    assert!(
        cert.sets.len() >= 13,
        "{} sets, dropped {:?}",
        cert.sets.len(),
        cert.dropped
    );
    for (set, facts) in cert.sets.iter().zip(v.facts()) {
        let rate = facts
            .contraction
            .unwrap_or_else(|| panic!("{}: no contraction", set.fixed_point));
        assert!(rate.lambda < 1.0);
    }
}

/// The arrival issue's example: from (−0.2, −0.25), outside every island,
/// the routed controller with its follower reaches `up` on the unstable
/// plant, with islands placed by hand on the equilibrium curve and with
/// automatic ones (`tests/fixtures/unstable_poly*.mpcbf`): every state
/// safe, every input certified, and the goal itself reached (the ball of
/// the goal tolerance about it, not only its island) within the bound the
/// follower started with (plus the steps before it started).
#[test]
fn the_unstable_example_reaches_up_from_the_issue_start() {
    use mpcbf_runtime::{Controller, Model, Settings, workspace_len};
    for fixture in ["unstable_poly", "unstable_poly_auto"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(format!("tests/fixtures/{fixture}.mpcbf"));
        let p = compile(&std::fs::read_to_string(&path).unwrap());
        let c = mpcbf_codegen::compile(p, None, &Default::default()).unwrap();
        let model = c.model();
        let goal = c.graph.goal;
        assert_eq!(c.lowered.fixed_point(goal), "up");
        let mut buf = vec![0.0; workspace_len(model.dims())];
        let mut ctl = Controller::new(model.clone(), &mut buf, Settings::default()).unwrap();
        let (mut x, mut u, mut next) = (vec![-0.2, -0.25], vec![0.0], vec![0.0; 2]);
        let mut g = vec![0.0; model.dims().n_safe];
        // (step, budget) when the follower first had a bound.
        let mut started: Option<(usize, usize)> = None;
        // The bounds end in the goal's ball, not at an island's edge where
        // the issue's loop sat for 6000 steps: in `{V ≤ ε}` when the goal's
        // law has a leg into it, else in the goal's island, which then lies
        // in the ball (`up`'s semi-axes are 0.04 and 0.01 here).
        let eps = c.graph.arrival[goal].launch.unwrap_or(1.0);
        let mut arrived = None;
        for t in 0..40_000 {
            if 1.0 - model.h(goal, &x) <= eps {
                let center = &c.lowered.sets[goal].center;
                let d = x
                    .iter()
                    .zip(center)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    .sqrt();
                assert!(d <= c.lowered.goal_tolerance, "{fixture}: {d} from `up`");
                arrived = Some(t);
                break;
            }
            let st = ctl.step(&x, &mut u);
            assert!(st.is_certified(), "{fixture}: step {t}: {st:?}");
            if started.is_none()
                && let Some(b) = ctl.arrival()
            {
                started = Some((t, b));
            }
            model.step(&x, &u, &mut next);
            std::mem::swap(&mut x, &mut next);
            model.safe_values(&x, &mut g);
            assert!(
                g.iter().all(|v| *v >= 0.0),
                "{fixture}: step {t}: unsafe {x:?}"
            );
        }
        let (t0, budget) =
            started.unwrap_or_else(|| panic!("{fixture}: the follower never started"));
        let t = arrived.unwrap_or_else(|| panic!("{fixture}: `up`'s ball not reached, at {x:?}"));
        // The budget read after step t0 counts from step t0 + 1.
        assert!(
            t <= t0 + 1 + budget,
            "{fixture}: in `up`'s ball at {t}, bound {t0} + 1 + {budget}"
        );
        eprintln!(
            "{fixture}: within {} of `up` at step {t} (the follower's bound: {t0} + 1 + {budget})",
            c.lowered.goal_tolerance
        );
    }
}

//! Automatic fixed points (`auto = spacing(s)` / `count(n)`, docs/routing.md):
//! placed on the equilibrium manifold inside the safe set, deterministic,
//! combined with named points; synthesis drops the ones without a certified
//! set and says so, verification refuses any other missing set, and the maze
//! they build is crossed to its goal.

use mpcbf_codegen::certify::certificate::{Certificate, Dropped};
use mpcbf_codegen::certify::verify::verify;
use mpcbf_sim::{Kind, Options, run, scenarios};
use mpcbf_tests::root;

fn spec(name: &str) -> String {
    std::fs::read_to_string(root().join(format!("specs/{name}.mpcbf"))).unwrap()
}

/// A point mass on a line, for a small grid: rest states `(px, 0)`,
/// `-2 ≤ px ≤ 2`, with `auto` given by `form` after `named`.
fn line(named: &str, form: &str) -> String {
    format!(
        "system line
states px, vx
inputs ax
dynamics continuous {{
    A = [[0, 1], [0, 0]]
    B = [[0], [1]]
}}
discretization {{ method = zoh, dt = 0.1 }}
safe_set {{
    -2 <= px <= 2
    -1 <= vx <= 1
}}
input_constraints {{ -1 <= ax <= 1 }}
fixed_points {{
    {named}
    auto = {form}
}}
mpc {{
    horizon = 8
    goal    = [0, 0]
}}
"
    )
}

#[test]
fn auto_points_are_equilibria_inside_the_safe_set_on_a_grid() {
    let p = mpcbf_dsl::compile(&spec("maze"), "maze.mpcbf").unwrap();
    let again = mpcbf_dsl::compile(&spec("maze"), "maze.mpcbf").unwrap();
    assert_eq!(p, again, "placement is deterministic");
    assert_eq!(p.fixed_points[0].name, "goal");
    assert!(!p.fixed_points[0].auto);
    let auto: Vec<_> = p.fixed_points.iter().filter(|f| f.auto).collect();
    // 12 × 6 grid points 0.5 apart, less those in a pillar or on its edge.
    assert_eq!(auto.len(), 56);
    let (a, b, c) = (&p.discrete.a, &p.discrete.b, &p.discrete.c);
    for f in &auto {
        let (x, u) = (&f.state, &f.input);
        let residual = (0..x.len())
            .map(|i| {
                let ax: f64 = (0..x.len()).map(|j| a[(i, j)] * x[j]).sum();
                let bu: f64 = (0..u.len()).map(|j| b[(i, j)] * u[j]).sum();
                (ax + bu + c[i] - x[i]).abs()
            })
            .fold(0.0, f64::max);
        // Rest states of a double integrator with ū = 0: exact.
        assert!(residual <= 1e-15, "{}: residual {residual}", f.name);
        assert!(
            f.safe_margin > 0.0 && p.safe_margin(&f.state) > 0.0,
            "{}",
            f.name
        );
        // On the grid: px = −2.75 + 0.5 i, py = −1.25 + 0.5 j (1e-12: sums
        // of exact binary fractions).
        for (v, first) in [(f.state[0], -2.75), (f.state[1], -1.25)] {
            let k = (v - first) / 0.5;
            assert!((k - k.round()).abs() <= 1e-12, "{}: {v}", f.name);
        }
        assert_eq!((f.state[2], f.state[3]), (0.0, 0.0));
    }
}

#[test]
fn named_points_are_kept_and_the_grid_avoids_them() {
    let p = mpcbf_dsl::compile(&line("home = [0.1, 0]", "spacing(0.8)"), "line").unwrap();
    let names: Vec<&str> = p.fixed_points.iter().map(|f| f.name.as_str()).collect();
    // The grid −1.6, −0.8, 0, 0.8, 1.6 loses 0, within half a spacing of home.
    assert_eq!(names, ["home", "auto_0", "auto_1", "auto_3", "auto_4"]);
    let p = mpcbf_dsl::compile(&line("", "count(4)"), "line").unwrap();
    let px: Vec<f64> = p.fixed_points.iter().map(|f| f.state[0]).collect();
    // Four points 1 apart, centered: ±0.5, ±1.5 (exact binary fractions).
    assert_eq!(px, [-1.5, -0.5, 0.5, 1.5]);
}

/// A Duffing oscillator `x'' = x − x³ − 0.5 x' + u` whose state is bounded
/// by the disc `x² + v² ≤ 2` alone, or by the disc and the range the disc
/// implies, `extra`; `auto = spacing(0.3)`.
fn duffing(extra: &str) -> String {
    format!(
        "system duffing
states x, v
inputs u
dynamics polynomial continuous {{
    x' = v
    v' = x - x^3 - 0.5*v + u
}}
discretization {{ method = euler, dt = 0.05 }}
safe_set {{
    x^2 + v^2 <= 2
    {extra}
}}
input_constraints {{ -1 <= u <= 1 }}
fixed_points {{
    origin = [0, 0]
    auto   = spacing(0.3)
}}
mpc {{
    horizon = 10
    goal    = origin
}}
"
    )
}

#[test]
fn a_disc_bounds_the_grid_as_its_bounding_box_does() {
    // The disc alone once gave E0606 ("`x` is free on the equilibrium
    // manifold but not bounded"); it now bounds the grid by its box, which
    // is exactly what writing the box out gives.
    let disc = mpcbf_dsl::compile(&duffing(""), "duffing").unwrap();
    let r = 2f64.sqrt();
    let boxed = mpcbf_dsl::compile(&duffing(&format!("-{r:?} <= x <= {r:?}")), "duffing").unwrap();
    let points = |p: &mpcbf_dsl::Problem| -> Vec<(String, Vec<f64>)> {
        p.fixed_points
            .iter()
            .map(|f| (f.name.clone(), f.state.clone()))
            .collect()
    };
    assert_eq!(points(&disc), points(&boxed));
    let auto: Vec<_> = disc.fixed_points.iter().filter(|f| f.auto).collect();
    // x = ±0.3, ±0.6, ±0.9 around the origin (±1.2 needs |u| = 0.528, ±1.5
    // leaves the disc): the grid spans the disc's range of x.
    assert!(auto.len() >= 6, "{:?}", points(&disc));
    for f in &auto {
        assert!(disc.safe_margin(&f.state) > 0.0, "{} {:?}", f.name, f.state);
        // Rest states, `v = 0` to Newton's tolerance (10⁻¹³ relative).
        assert!(
            f.state[0].abs() < r && f.state[1].abs() <= 1e-13,
            "{:?}",
            f.state
        );
    }
    assert!(auto.iter().any(|f| f.state[0] < -0.5) && auto.iter().any(|f| f.state[0] > 0.5));
}

#[test]
fn synthesis_drops_auto_points_without_a_set_and_verification_checks_the_list() {
    let p = mpcbf_codegen::load(&root().join("specs/maze.mpcbf")).unwrap();
    let cert: Certificate = serde_json::from_str(
        &std::fs::read_to_string(root().join("specs/maze.cert.json")).unwrap(),
    )
    .unwrap();
    assert!(
        !cert.dropped.is_empty(),
        "the pillars' neighbours lose a few"
    );
    let set_names: Vec<&str> = cert.sets.iter().map(|s| s.fixed_point.as_str()).collect();
    for f in &p.fixed_points {
        let has = set_names.contains(&f.name.as_str());
        let dropped = cert.dropped.iter().any(|d| d.fixed_point == f.name);
        assert!(has != dropped, "{}: a set or a reason, exactly one", f.name);
        assert!(f.auto || has, "named point {} has no set", f.name);
    }
    assert!(
        cert.dropped
            .iter()
            .all(|d| !d.reason.is_empty() && !d.reason.contains('\n'))
    );
    assert!(verify(&p, cert.clone()).is_ok());
    // A named point may not be dropped.
    let mut named_dropped = cert.clone();
    named_dropped.sets.remove(0);
    named_dropped.dropped.push(Dropped {
        fixed_point: "goal".into(),
        reason: "edited".into(),
    });
    assert!(verify(&p, named_dropped).is_err());
    // An auto point's set may not vanish without being listed.
    let mut missing = cert.clone();
    missing.sets.pop();
    assert!(verify(&p, missing).is_err());
    // Nor may a listed point keep a set.
    let mut both = cert;
    let kept = both.sets[1].fixed_point.clone();
    both.dropped.push(Dropped {
        fixed_point: kept,
        reason: "edited".into(),
    });
    assert!(verify(&p, both).is_err());
}

#[test]
fn parallel_synthesis_is_deterministic() {
    let p = mpcbf_dsl::compile(&line("", "spacing(0.8)"), "line").unwrap();
    let json = |threads: usize| {
        let opts = mpcbf_codegen::certify::synth::Options {
            threads,
            ..Default::default()
        };
        let (cert, _) = mpcbf_codegen::certify::synth::synthesize(&p, &opts).unwrap();
        assert_eq!(cert.get().sets.len(), 5);
        mpcbf_codegen::certify::certificate::to_json(&cert).unwrap()
    };
    // One thread, and more threads than points: the same bytes.
    assert_eq!(json(1), json(8));
}

/// The acceptance for a maze: with its automatic islands MPCBF
/// crosses to the goal, safely; tracking the goal alone it does not.
#[test]
fn the_maze_is_crossed_to_its_goal() {
    let maze = mpcbf_codegen::compile_committed(&root().join("specs/maze.mpcbf")).unwrap();
    let start = scenarios(&maze.problem).remove(0);
    let (on, _) = run(&maze, Kind::Mpcbf, &start, &Options::default());
    assert_eq!((on.violations, on.infeasible_steps), (0, 0));
    assert!(on.goal_reached_at.is_some(), "{on:?}");
    assert!(on.islands.len() >= 5, "{:?}", on.islands);
    let off = Options {
        route: false,
        ..Options::default()
    };
    let (off, _) = run(&maze, Kind::Mpcbf, &start, &off);
    assert_eq!(off.violations, 0);
    assert!(off.goal_reached_at.is_none());
}

//! The route follower's proof, checked from outside (docs/routing.md,
//! "Arrival"): launch sets hold for sampled states, the follower alone
//! (every solve failed) brings sampled starts to the goal (its ball) within
//! the printed bound with certified inputs only. What it costs on the
//! specs' scenarios is in `tests/tests/routing.rs`.
//!
//! Sizes: `MPCBF_LAUNCH_SAMPLES` states per launch set (default 16) and
//! `MPCBF_ARRIVAL_STARTS` starts per spec (default 12; the full
//! size is 500); `MPCBF_ARRIVAL_SPECS=van_der_pol,maze` runs only those.

mod common;

use common::arrival::{
    Lcg, compiled, corrected, form, inputs_pass, launch_passes, safe, selected, size, state_passes,
};
use mpcbf_codegen::Compiled;
use mpcbf_runtime::{Controller, Model, Settings, Status, Switches, workspace_len};

/// The specs whose islands have arrival bounds: launch points at the
/// centers (the first two) and on the way to exit points (the others,
/// whose plans from a center reach no other island within N steps). The
/// committed ones, and the arrival issue's unstable polynomial plant
/// (`tests/fixtures/unstable_poly.mpcbf`, synthesized here); its and Van
/// der Pol's approaches follow a curved equilibrium manifold. Three have a
/// disturbance (van_der_pol_continuous's is its sampling gap): their plans
/// are verified against the tube, and so are the launch sets' and
/// approaches' checks here. The last is linear2d with the fixed point
/// between `origin` and `upper` that `synth` asks for
/// (`tests/fixtures/linear2d_midpoint.mpcbf`); linear2d itself has none.
const SPECS: [&str; 10] = [
    "maze",
    "double_integrator_auto",
    "double_integrator",
    "quadrotor",
    "van_der_pol",
    UNSTABLE,
    "double_integrator_robust",
    "van_der_pol_robust",
    "van_der_pol_continuous",
    "fixtures/linear2d_midpoint",
];

/// The unstable polynomial fixture among [`SPECS`].
const UNSTABLE: &str = "fixtures/unstable_poly";

/// Starts per spec: the fixture's closed loop crosses 24 islands in some
/// 20 000 steps, so it gets a quarter of the others' (at least one).
fn starts_of(spec: &str, n: usize) -> usize {
    if spec == UNSTABLE { n.div_ceil(4) } else { n }
}

/// From states sampled in each launch set (boundary included), the launch
/// plan corrected by `K_j` keeps every input in its box and every state
/// safe (with a tube, the tightened checks the runtime verifies), and ends
/// in the next island: what `launch::level` proves for all.
#[test]
fn launch_sets_hold_for_sampled_states() {
    let samples = size("MPCBF_LAUNCH_SAMPLES", 16);
    for spec in SPECS.into_iter().filter(|s| selected(s)) {
        let c = compiled(spec);
        let model = c.model();
        let l = &c.lowered;
        let nx = l.dims.nx;
        let mut rng = Lcg(7);
        let mut launched = 0;
        for (j, a) in c.graph.arrival.iter().enumerate() {
            let (Some(plan), Some(eps), Some(k)) = (&a.plan, a.launch, a.next) else {
                continue;
            };
            launched += 1;
            let set = &l.sets[j];
            // The launch point: the plan's first state.
            let point = &plan.states[..nx];
            for i in 0..samples {
                let e = rng.in_ellipsoid(&set.p, eps, i);
                let x: Vec<f64> = point.iter().zip(&e).map(|(c, e)| c + e).collect();
                if let Err(why) = launch_passes(&model, l, j, k, plan, &x) {
                    panic!(
                        "{spec}: {} → {}: sample {i}: {why}",
                        l.fixed_point(j),
                        l.fixed_point(k)
                    );
                }
            }
        }
        // Not vacuous: most islands of these specs have a launch set.
        assert!(
            2 * launched > l.sets.len(),
            "{spec}: {launched} of {} islands launch",
            l.sets.len()
        );
    }
}

/// What `approach` proves, from sampled states: about every hop's
/// reference `r_i` with radius `ρ_i`, the law `u = ū_i + K (x − r_i)`
/// keeps the inputs in their box and the state in `C_j` (so safe) from
/// anywhere within `ρ_i` of `r_i`, and brings it within `ρ_i/2` in `T`
/// steps; `C_j`'s own law brings any state of `C_j` within `ρ_0/2` of
/// `x̄_j` in `S` steps; from within `ρ_i/2` of `r_i` the state is within
/// `ρ_{i+1}` of the next. On a segment (linear dynamics) every `ρ_i` is
/// `r`; on a curve (polynomial) the references are tabulated equilibria.
/// Tolerance: none; the claims are strict inequalities checked in floating
/// point on the nominal model, but for the ball's `1e-9` relative.
#[test]
fn approaches_hold_for_sampled_states() {
    let samples = size("MPCBF_LAUNCH_SAMPLES", 16);
    let mut approached = 0;
    let mut curved = 0;
    for spec in SPECS.into_iter().filter(|s| selected(s)) {
        let c = compiled(spec);
        let model = c.model();
        let l = &c.lowered;
        let (nx, nu) = (l.dims.nx, l.dims.nu);
        let mut rng = Lcg(5);
        for (j, a) in c.graph.arrival.iter().enumerate() {
            let (Some(ap), Some(plan)) = (&a.approach, &a.plan) else {
                continue;
            };
            approached += 1;
            let set = &l.sets[j];
            let name = l.fixed_point(j);
            let e = &plan.states[..nx];
            let h = ap.hops;
            let width = nx + nu + 1;
            let tabulated = !ap.refs.is_empty();
            if tabulated {
                curved += 1;
                assert_eq!(ap.refs.len(), h * width, "{spec} {name}");
                let last = &ap.refs[(h - 1) * width..];
                assert_eq!(&last[..nx], e, "{spec} {name}: r_H = e");
            }
            // (r_i, ū_i, ρ_i), i = 0 … H.
            let reference = |i: usize| -> (Vec<f64>, Vec<f64>, f64) {
                if i == 0 {
                    return (set.center.clone(), set.input.clone(), ap.radius);
                }
                if tabulated {
                    let row = &ap.refs[(i - 1) * width..i * width];
                    return (row[..nx].to_vec(), row[nx..nx + nu].to_vec(), row[nx + nu]);
                }
                let th = i as f64 / h as f64;
                let x: Vec<f64> = (0..nx)
                    .map(|q| set.center[q] + th * (e[q] - set.center[q]))
                    .collect();
                let u: Vec<f64> = (0..nu)
                    .map(|q| set.input[q] + th * (plan.point_input[q] - set.input[q]))
                    .collect();
                (x, u, ap.radius)
            };
            for i in 0..h {
                let (a, _, ra) = reference(i);
                let (b, ub, rb) = reference(i + 1);
                assert!(
                    form(&set.p, &a, &b).sqrt() + 0.5 * ra <= rb * (1.0 + 1e-12),
                    "{spec} {name}: hop {i}"
                );
                // Every reference is an equilibrium (to Newton's 1e-13).
                let mut next = vec![0.0; nx];
                model.step(&b, &ub, &mut next);
                let off = next
                    .iter()
                    .zip(&b)
                    .map(|(n, b)| (n - b).abs())
                    .fold(0.0, f64::max);
                assert!(
                    off <= 1e-12,
                    "{spec} {name}: reference {} off by {off}",
                    i + 1
                );
            }
            // The launch set holds the last reference's ball.
            let (_, _, r_last) = reference(h);
            assert!(
                r_last * r_last <= a.launch.unwrap(),
                "{spec} {name}: r² > ε"
            );
            let hops = [1, h / 2, h.saturating_sub(1).max(1)];
            for (n, &i) in hops.iter().cycle().take(samples).enumerate() {
                let (rx, ru, r) = reference(i);
                let d = rng.in_ellipsoid(&set.p, r * r, n);
                let mut x: Vec<f64> = rx.iter().zip(&d).map(|(c, d)| c + d).collect();
                let mut halved = false;
                for t in 0..ap.wait {
                    let u = corrected(&set.k, &ru, &x, &rx);
                    assert!(
                        inputs_pass(l, None, &u),
                        "{spec} {name}: hop {i} step {t}: input {u:?}"
                    );
                    let mut next = vec![0.0; nx];
                    model.step(&x, &u, &mut next);
                    x = next;
                    let horizon = l.dims.horizon;
                    assert!(
                        model.h(j, &x) >= 0.0 && state_passes(&model, l, horizon, &x),
                        "{spec} {name}: hop {i} step {t}: left C_j"
                    );
                    assert!(form(&set.p, &x, &rx) <= r * r * (1.0 + 1e-9));
                    halved |= form(&set.p, &x, &rx) <= 0.25 * r * r;
                }
                assert!(
                    halved,
                    "{spec} {name}: hop {i}: not halved in {} steps",
                    ap.wait
                );
            }
            for n in 0..samples {
                let d = rng.in_ellipsoid(&set.p, 1.0, n);
                let mut x: Vec<f64> = set.center.iter().zip(&d).map(|(c, d)| c + d).collect();
                let mut u = vec![0.0; nu];
                for _ in 0..ap.settle {
                    model.local_law(j, &x, &mut u);
                    let mut next = vec![0.0; nx];
                    model.step(&x, &u, &mut next);
                    x = next;
                }
                assert!(
                    form(&set.p, &x, &set.center) <= 0.25 * ap.radius * ap.radius,
                    "{spec} {name}: not settled in {} steps",
                    ap.settle
                );
            }
        }
    }
    // Not vacuous: the double integrator's and the quadrotor's islands
    // launch from points on the way out, and most of the fixture's from
    // points on its curve (checked when every spec ran).
    if std::env::var("MPCBF_ARRIVAL_SPECS").is_err() {
        assert!(approached >= 4, "{approached} approaches");
        assert!(curved >= 20, "{curved} approaches along a curve");
    }
}

/// A start sampled in an island with a bound: the island, the state and
/// the island's printed bound.
struct Start {
    island: usize,
    x0: Vec<f64>,
    bound: usize,
}

/// `n` starts in the islands with a bound (the goal's too when it has a
/// leg into the goal's ball), spread over them, each drawn uniformly in its
/// island with every fourth on the boundary.
fn starts(c: &Compiled, n: usize, seed: u64) -> Vec<Start> {
    let l = &c.lowered;
    let g = c.graph.goal;
    let bounded: Vec<usize> = (0..l.sets.len())
        .filter(|&j| {
            c.graph.arrival[j].bound.is_some_and(|b| b > 0)
                && (j != g || c.graph.arrival[j].launch.is_some())
        })
        .collect();
    let mut rng = Lcg(seed);
    (0..n)
        .map(|i| {
            let j = bounded[i * 7919 % bounded.len()];
            let set = &l.sets[j];
            let e = rng.in_ellipsoid(&set.p, 1.0, i + 1);
            Start {
                island: j,
                x0: set.center.iter().zip(&e).map(|(c, e)| c + e).collect(),
                bound: c.graph.arrival[j].reach.unwrap(),
            }
        })
        .collect()
}

/// Whether `x` has arrived where the bounds end: in the goal's ball
/// `{V_g ≤ ε_g}` when the goal's island has a leg into it, else in the
/// goal's island; either must then lie within the spec's goal tolerance of
/// the goal when the claim is that (checked here in the Euclidean norm),
/// which it is unless the goal's law has no count into the ball.
fn arrived(c: &Compiled, model: &impl Model, x: &[f64]) -> bool {
    let g = c.graph.goal;
    // Without a leg the goal's island is the end; when it lies inside the
    // ball (its largest semi-axis within the tolerance) that is arriving too.
    let small = c.lowered.sets[g].facts.semi_axes[0] <= c.lowered.goal_tolerance;
    match c.graph.arrival[g].launch.or(small.then_some(1.0)) {
        Some(eps) => {
            let inside = 1.0 - model.h(g, x) <= eps;
            if inside {
                let center = &c.lowered.sets[g].center;
                let d = x
                    .iter()
                    .zip(center)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>();
                // Tolerance: the level is rounded down by 1e-9 relative, so
                // the ball holds to far below this.
                let tol = c.lowered.goal_tolerance;
                assert!(
                    d.sqrt() <= tol * (1.0 + 1e-12),
                    "in V ≤ ε at distance {}",
                    d.sqrt()
                );
            }
            inside
        }
        None => model.h(g, x) >= 0.0,
    }
}

/// Steps the nominal closed loop from `x0` until the state has arrived
/// ([`arrived`]) or `cap` steps have passed, checking every state safe;
/// `each` sees every step's index and status. The steps taken, `None` at
/// the cap.
fn drive<M: Model + Clone>(
    ctl: &mut Controller<'_, M>,
    c: &Compiled,
    x0: &[f64],
    cap: usize,
    mut each: impl FnMut(usize, Status, &Controller<'_, M>),
) -> Option<usize> {
    let model = c.model();
    let (nx, nu) = (c.lowered.dims.nx, c.lowered.dims.nu);
    let (mut x, mut u, mut next) = (x0.to_vec(), vec![0.0; nu], vec![0.0; nx]);
    for t in 0..cap {
        if arrived(c, &model, &x) {
            return Some(t);
        }
        let st = ctl.step(&x, &mut u);
        each(t, st, ctl);
        model.step(&x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
        assert!(safe(&model, &x), "step {t}: unsafe at {x:?}");
    }
    arrived(c, &model, &x).then_some(cap)
}

/// With every solve failed only the follower acts: from starts sampled in
/// islands with a bound it reaches the goal (its ball) within that bound
/// (the theorem) and within a few thousand steps (its practice), every
/// input certified, every state safe, and its budget falls by one a step.
#[test]
fn the_follower_alone_reaches_the_goal_within_the_bound() {
    let n = size("MPCBF_ARRIVAL_STARTS", 12);
    const CAP: usize = 30_000;
    for spec in SPECS.into_iter().filter(|s| selected(s)) {
        let c = compiled(spec);
        let model = c.model();
        let mut buf = vec![0.0; workspace_len(model.dims())];
        let mut ctl = Controller::new(model, &mut buf, Settings::default()).unwrap();
        let mut longest = 0;
        for (i, s) in starts(&c, starts_of(spec, n), 11).iter().enumerate() {
            ctl.reset();
            ctl.inject_solver_failure(true);
            let mut budget: Option<usize> = None;
            let steps = drive(&mut ctl, &c, &s.x0, CAP.min(s.bound), |t, st, ctl| {
                assert!(
                    matches!(st, Status::Follower { .. }),
                    "{spec}: start {i} step {t}: {st:?}"
                );
                assert!(st.is_certified());
                let now = ctl.arrival();
                if let (Some(b), Some(n)) = (budget, now) {
                    assert_eq!(
                        n + 1,
                        b,
                        "{spec}: start {i} step {t}: the budget falls by one"
                    );
                }
                assert!(
                    now.is_some_and(|n| n < s.bound),
                    "{spec}: start {i} step {t}: budget {now:?}"
                );
                budget = now;
            });
            let Some(steps) = steps else {
                panic!(
                    "{spec}: start {i} in {} not there within {}",
                    c.lowered.fixed_point(s.island),
                    s.bound
                );
            };
            longest = longest.max(steps);
        }
        let n = starts_of(spec, n);
        eprintln!("{spec}: {n} starts, the slowest at the goal after {longest} steps");
    }
}

/// The claim itself, with the solver on: from starts sampled anywhere in
/// islands with a bound, the routed controller with its follower enters
/// the goal (its ball) within the printed bound, every input certified and
/// every state safe. The routed controller without the follower runs from
/// the same starts for the record (no claim is made about it).
#[test]
fn the_closed_loop_reaches_the_goal_within_the_bound() {
    let n = size("MPCBF_ARRIVAL_STARTS", 12);
    let unfollowed = Switches {
        follow: false,
        ..Switches::FIRMWARE
    };
    for spec in SPECS.into_iter().filter(|s| selected(s)) {
        let c = compiled(spec);
        let model = c.model();
        let mut buf = vec![0.0; workspace_len(model.dims())];
        let mut ctl = Controller::new(model.clone(), &mut buf, Settings::default()).unwrap();
        let mut buf2 = vec![0.0; workspace_len(model.dims())];
        let mut plain = Controller::new(model, &mut buf2, Settings::default()).unwrap();
        plain.set_switches(unfollowed);
        let (mut longest, mut overrides) = (0, 0);
        let (mut plain_longest, mut plain_missed) = (0, 0);
        let n = starts_of(spec, n);
        for (i, s) in starts(&c, n, 13).iter().enumerate() {
            ctl.reset();
            let steps = drive(&mut ctl, &c, &s.x0, s.bound, |t, st, _| {
                assert!(st.is_certified(), "{spec}: start {i} step {t}: {st:?}");
                overrides += usize::from(matches!(st, Status::Follower { .. }));
            });
            let Some(steps) = steps else {
                panic!(
                    "{spec}: start {i} in {} not there within {}",
                    c.lowered.fixed_point(s.island),
                    s.bound
                );
            };
            longest = longest.max(steps);
            plain.reset();
            match drive(&mut plain, &c, &s.x0, s.bound, |_, _, _| {}) {
                Some(t) => plain_longest = plain_longest.max(t),
                None => plain_missed += 1,
            }
        }
        eprintln!(
            "{spec}: {n} starts, the slowest at the goal after {longest} steps, {overrides} follower steps; without the follower {plain_missed} missed the bound, the slowest of the others after {plain_longest}"
        );
    }
}

/// Starts outside every island (drawn about the islands, safe, in none):
/// when the first step's verified plan enters an island with a bound, the
/// follower starts with that plan's entry plus the island's `R` as its
/// budget, and the closed loop arrives at the goal within it, every
/// input certified and every state safe: with the solver on, and with every
/// solve failed from the second step on (the follower's shifted plan, then
/// its launches and laws). Starts whose first plan enters no island with a
/// bound are not covered (`Controller::arrival` stays `None`) and skipped;
/// each spec covers some. The fixture's 20 000-step loops are left to
/// `the_unstable_example_reaches_up_from_the_issue_start`.
#[test]
fn starts_outside_every_island_are_bound_from_the_first_plan() {
    let n = size("MPCBF_ARRIVAL_STARTS", 12);
    for spec in SPECS.into_iter().filter(|s| selected(s) && *s != UNSTABLE) {
        let c = compiled(spec);
        let l = &c.lowered;
        let model = c.model();
        let (nx, nu) = (l.dims.nx, l.dims.nu);
        let mut buf = vec![0.0; workspace_len(model.dims())];
        let mut ctl = Controller::new(model.clone(), &mut buf, Settings::default()).unwrap();
        let mut rng = Lcg(17);
        let (mut drawn, mut covered, mut longest) = (0, 0, 0);
        for i in 0..200 * n {
            if covered == n {
                break;
            }
            let j = i % l.sets.len();
            let set = &l.sets[j];
            let e = rng.in_ellipsoid(&set.p, 2.25, i + 1);
            let x0: Vec<f64> = set.center.iter().zip(&e).map(|(c, e)| c + e).collect();
            let inside = (0..l.sets.len()).any(|k| model.h(k, &x0) >= 0.0);
            if inside || !safe(&model, &x0) {
                continue;
            }
            drawn += 1;
            for fail in [false, true] {
                ctl.reset();
                ctl.inject_solver_failure(false);
                let (mut u, mut x) = (vec![0.0; nu], vec![0.0; nx]);
                let st = ctl.step(&x0, &mut u);
                let Some(budget) = ctl.arrival() else {
                    break;
                };
                assert!(st.is_certified(), "{spec}: start {i}: {st:?}");
                ctl.inject_solver_failure(fail);
                model.step(&x0, &u, &mut x);
                assert!(safe(&model, &x), "{spec}: start {i}: unsafe");
                let steps = drive(&mut ctl, &c, &x, budget, |t, st, _| {
                    assert!(st.is_certified(), "{spec}: start {i} step {t}: {st:?}");
                });
                let Some(steps) = steps else {
                    panic!(
                        "{spec}: start {i} (solves failed: {fail}) not there within 1 + {budget}"
                    )
                };
                longest = longest.max(steps + 1);
                covered += usize::from(!fail);
            }
        }
        eprintln!(
            "{spec}: {covered} of {drawn} starts outside every island covered, the slowest at the goal after {longest} steps"
        );
        assert!(covered > 0, "{spec}: no start outside the islands covered");
    }
}

/// Under a disturbance the anchor's witness must not outlive its proof
/// (the arrival issue's review of the follower). From halfway out of `left`
/// (in no other island) on van_der_pol_robust, with every solve failed so that only the follower
/// acts, an adversary picks every step the vertex of the disturbance box
/// that leaves the state farthest from the center in `P_left`, and the
/// law's contraction never brings it into the launch set `V ≤ ε` (ε is
/// 4·10⁻⁴ here). The follower must then give the witness up once its
/// `S_j` steering steps are spent, and restart with a fresh budget, rather
/// than steer on while the budget runs out: the budget falls by one for at
/// most `S_j + 2` steps in a row, and is 0 only in the goal's island. Before
/// the fix it fell for the rest of the run and reached 0 in `left`, a
/// bound that was false, after which it refused every solver plan.
#[test]
fn a_disturbed_anchor_gives_up_its_witness_when_its_steering_count_runs_out() {
    const STEPS: usize = 2500;
    let c = compiled("van_der_pol_robust");
    let l = &c.lowered;
    let model = c.model();
    let j = (0..l.sets.len())
        .find(|&j| l.fixed_point(j) == "left")
        .unwrap();
    let steer = c.graph.arrival[j].steer.unwrap();
    let w = c.problem.disturbance.as_ref().unwrap();
    let (nx, nu) = (l.dims.nx, l.dims.nu);
    let mut buf = vec![0.0; workspace_len(model.dims())];
    let mut ctl = Controller::new(model.clone(), &mut buf, Settings::default()).unwrap();
    ctl.inject_solver_failure(true);
    // Halfway out of `left` (V = 0.5) along its first state, on the side
    // away from the other islands (`left` is the one at negative x), where
    // the law has to steer toward the launch set about the center.
    let mut x = l.sets[j].center.clone();
    x[0] -= (0.5 / l.sets[j].p[0]).sqrt();
    assert!(
        (0..l.sets.len()).all(|i| i == j || model.h(i, &x) < 0.0),
        "{x:?} only in `left`"
    );
    let (mut u, mut next) = (vec![0.0; nu], vec![0.0; nx]);
    let (mut falling, mut longest, mut restarts) = (0usize, 0usize, 0usize);
    let mut last: Option<usize> = None;
    for t in 0..STEPS {
        if model.h(c.graph.goal, &x) >= 0.0 {
            break;
        }
        let st = ctl.step(&x, &mut u);
        assert!(st.is_certified(), "step {t}: {st:?}");
        let now = ctl.arrival();
        assert!(
            now != Some(0),
            "step {t}: a budget of 0 outside the goal's island, at {x:?}"
        );
        match (last, now) {
            (Some(b), Some(n)) if n + 1 == b => falling += 1,
            (Some(b), Some(n)) if n > b => {
                restarts += 1;
                falling = 0;
            }
            _ => falling = 0,
        }
        longest = longest.max(falling);
        assert!(
            falling <= steer + 2,
            "step {t}: the budget fell {falling} steps in a row, S = {steer}"
        );
        last = now;
        model.step(&x, &u, &mut next);
        // The vertex of W farthest from `left`'s center in its P.
        let mut best = (f64::NEG_INFINITY, next.clone());
        for bits in 0..1usize << nx {
            let cand: Vec<f64> = (0..nx)
                .map(|i| {
                    next[i]
                        + if bits >> i & 1 == 1 {
                            w.upper[i]
                        } else {
                            w.lower[i]
                        }
                })
                .collect();
            let v = form(&l.sets[j].p, &cand, &l.sets[j].center);
            if v > best.0 {
                best = (v, cand);
            }
        }
        x = best.1;
        assert!(safe(&model, &x), "step {t}: unsafe at {x:?}");
    }
    // The run must have exercised the case: the adversary kept the state
    // out of the launch set long enough for a restart.
    assert!(
        restarts > 0,
        "no restart: the adversary never held the state out"
    );
    eprintln!(
        "van_der_pol_robust under the adversary from `left`, solves failed: the budget fell at \
         most {longest} steps in a row (S = {steer}), {restarts} restarts"
    );
}

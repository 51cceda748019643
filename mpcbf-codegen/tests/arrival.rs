//! The route follower's proof, checked from outside (docs/routing.md,
//! "Arrival"): launch sets hold for sampled states, the follower alone
//! (every solve failed) brings sampled starts to the goal's island within
//! the printed bound with certified inputs only. What it costs on the
//! specs' scenarios is in `tests/tests/routing.rs`.
//!
//! Sizes: `MPCBF_LAUNCH_SAMPLES` states per launch set (default 16) and
//! `MPCBF_ARRIVAL_STARTS` starts per spec (default 12; the full
//! size is 500); `MPCBF_ARRIVAL_SPECS=van_der_pol,maze` runs only those.

use std::path::Path;

use mpcbf_codegen::Compiled;
use mpcbf_codegen::lower::Lowered;
use mpcbf_runtime::{Controller, Model, Settings, Status, workspace_len};
use nalgebra::{DMatrix, DVector};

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

/// A committed spec with its certificate, or a fixture (`fixtures/…`,
/// synthesized here).
fn compiled(spec: &str) -> Compiled {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    if let Some(name) = spec.strip_prefix("fixtures/") {
        let path = root.join("tests").join(format!("{spec}.mpcbf"));
        let text = std::fs::read_to_string(&path).unwrap();
        let p = mpcbf_dsl::compile(&text, &format!("{name}.mpcbf")).unwrap();
        return mpcbf_codegen::compile(p, None, &Default::default()).unwrap();
    }
    let root = root.join("..");
    mpcbf_codegen::compile_committed(&root.join(format!("specs/{spec}.mpcbf"))).unwrap()
}

/// Whether `spec` is among `MPCBF_ARRIVAL_SPECS` (comma-separated names,
/// for full-size runs of some; every spec when unset).
fn selected(spec: &str) -> bool {
    match std::env::var("MPCBF_ARRIVAL_SPECS") {
        Ok(v) => v.split(',').any(|s| s == spec),
        Err(_) => true,
    }
}

/// Starts per spec: the fixture's closed loop crosses 24 islands in some
/// 20 000 steps, so it gets a quarter of the others' (at least one).
fn starts_of(spec: &str, n: usize) -> usize {
    if spec == UNSTABLE { n.div_ceil(4) } else { n }
}

fn size(var: &str, default: usize) -> usize {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A deterministic generator (64-bit LCG, top bits).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    /// A point of `{δ : δᵀPδ ≤ level}`: uniform direction, radius
    /// `√level · s` with `s` drawn, or 1 − 1e-12 (the boundary) every
    /// fourth draw.
    fn in_ellipsoid(&mut self, p: &[f64], level: f64, i: usize) -> Vec<f64> {
        let n = (p.len() as f64).sqrt() as usize;
        let pm = DMatrix::from_row_slice(n, n, p);
        let l = pm.cholesky().unwrap().l();
        let z = DVector::from_fn(n, |_, _| 2.0 * self.next() - 1.0);
        let z = z.normalize();
        let s = if i % 4 == 0 {
            1.0 - 1e-12
        } else {
            self.next().powf(1.0 / n as f64)
        };
        let e = l.transpose().try_inverse().unwrap() * z * (level.sqrt() * s);
        e.iter().copied().collect()
    }
}

/// Every safe-set value at `x` is ≥ 0.
fn safe(model: &impl Model, x: &[f64]) -> bool {
    let mut g = vec![0.0; model.dims().n_safe];
    model.safe_values(x, &mut g);
    g.iter().all(|v| *v >= 0.0)
}

/// Whether input `u` passes stage `t`'s check of the runtime's
/// verification: the box and the rows, with a tube tightened by its `T_t`
/// (`t = None`: by the largest over the horizon, for a law's rollout).
fn inputs_pass(l: &Lowered, t: Option<usize>, u: &[f64]) -> bool {
    let (nu, nr, n) = (l.dims.nu, l.dims.n_rows, l.dims.horizon);
    let stages: Vec<usize> = match t {
        Some(t) => vec![t],
        None => (0..n).collect(),
    };
    stages.into_iter().all(|t| {
        let tight = |table: &[f64], w: usize, i: usize| table[t * w + i];
        let boxed = (0..nu).all(|i| {
            let c = l.tube.as_ref().map_or(0.0, |b| tight(&b.inputs, nu, i));
            u[i] >= l.u_lower[i] + c && u[i] <= l.u_upper[i] - c
        });
        let rows = (0..nr).all(|r| {
            let c = l.tube.as_ref().map_or(0.0, |b| tight(&b.rows, nr, r));
            let v: f64 = (0..nu).map(|i| l.input_rows[r * nu + i] * u[i]).sum();
            v + c <= l.input_rows_rhs[r]
        });
        boxed && rows
    })
}

/// Whether state `x` passes stage `t`'s safe-set check of the runtime's
/// verification: `g_i ≥ 0`, with a tube `g_i − Σ_l ē_{t,l} |∂_l g_i| − κ_t ≥ 0`.
fn state_passes(model: &impl Model, l: &Lowered, t: usize, x: &[f64]) -> bool {
    let (nx, ns) = (l.dims.nx, l.dims.n_safe);
    let mut g = vec![0.0; ns];
    model.safe_values(x, &mut g);
    let Some(b) = &l.tube else {
        return g.iter().all(|v| *v >= 0.0);
    };
    let mut grad = vec![0.0; nx];
    (0..ns).all(|i| {
        model.safe_gradient(i, x, &mut grad);
        let e = &b.state[t * nx..(t + 1) * nx];
        let spread: f64 = e.iter().zip(&grad).map(|(e, g)| e * g.abs()).sum();
        g[i] - spread - b.safe[t * ns + i] >= 0.0
    })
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
        let (nx, nu, n) = (l.dims.nx, l.dims.nu, l.dims.horizon);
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
                let mut x: Vec<f64> = point.iter().zip(&e).map(|(c, e)| c + e).collect();
                for t in 0..n {
                    let (xp, up) = (
                        &plan.states[t * nx..(t + 1) * nx],
                        &plan.inputs[t * nu..(t + 1) * nu],
                    );
                    let u: Vec<f64> = (0..nu)
                        .map(|r| {
                            up[r]
                                + (0..nx)
                                    .map(|q| set.k[r * nx + q] * (x[q] - xp[q]))
                                    .sum::<f64>()
                        })
                        .collect();
                    assert!(
                        inputs_pass(l, Some(t), &u),
                        "{spec}: {} sample {i} stage {t}: input {u:?} fails its check",
                        l.fixed_point(j),
                    );
                    let mut next = vec![0.0; nx];
                    model.step(&x, &u, &mut next);
                    x = next;
                    assert!(
                        state_passes(&model, l, t + 1, &x),
                        "{spec}: {} sample {i} stage {}: unsafe",
                        l.fixed_point(j),
                        t + 1
                    );
                }
                let h = model.h(k, &x);
                assert!(
                    h >= 0.0,
                    "{spec}: {} → {}: sample {i} ends outside, h = {h}",
                    l.fixed_point(j),
                    l.fixed_point(k)
                );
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

/// `(x − y)ᵀ P (x − y)`.
fn form(p: &[f64], x: &[f64], y: &[f64]) -> f64 {
    let n = x.len();
    (0..n)
        .map(|a| (x[a] - y[a]) * (0..n).map(|b| p[a * n + b] * (x[b] - y[b])).sum::<f64>())
        .sum()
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
                    let u: Vec<f64> = (0..nu)
                        .map(|q| {
                            ru[q]
                                + (0..nx)
                                    .map(|z| set.k[q * nx + z] * (x[z] - rx[z]))
                                    .sum::<f64>()
                        })
                        .collect();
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

/// `n` starts in the islands with a bound (the goal's excluded), spread
/// over them, each drawn uniformly in its island with every fourth on the
/// boundary.
fn starts(c: &Compiled, n: usize, seed: u64) -> Vec<Start> {
    let l = &c.lowered;
    let bounded: Vec<usize> = (0..l.sets.len())
        .filter(|&j| j != c.graph.goal && c.graph.arrival[j].bound.is_some())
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

/// Steps the nominal closed loop from `x0` until the state is in the
/// goal's island or `cap` steps have passed, checking every state safe;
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
        if model.h(c.graph.goal, &x) >= 0.0 {
            return Some(t);
        }
        let st = ctl.step(&x, &mut u);
        each(t, st, ctl);
        model.step(&x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
        assert!(safe(&model, &x), "step {t}: unsafe at {x:?}");
    }
    (model.h(c.graph.goal, &x) >= 0.0).then_some(cap)
}

/// With every solve failed only the follower acts: from starts sampled in
/// islands with a bound it reaches the goal's island within that bound
/// (the theorem) and within a few thousand steps (its practice), every
/// input certified, every state safe, and its budget falls by one a step.
#[test]
fn the_follower_alone_reaches_the_goal_island_within_the_bound() {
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
        eprintln!("{spec}: {n} starts, the slowest in the goal's island after {longest} steps");
    }
}

/// The claim itself, with the solver on: from starts sampled anywhere in
/// islands with a bound, the routed controller with its follower enters
/// the goal's island within the printed bound, every input certified and
/// every state safe. The routed controller without the follower runs from
/// the same starts for the record (no claim is made about it).
#[test]
fn the_closed_loop_reaches_the_goal_island_within_the_bound() {
    let n = size("MPCBF_ARRIVAL_STARTS", 12);
    let unfollowed = Settings {
        follow: false,
        ..Settings::default()
    };
    for spec in SPECS.into_iter().filter(|s| selected(s)) {
        let c = compiled(spec);
        let model = c.model();
        let mut buf = vec![0.0; workspace_len(model.dims())];
        let mut ctl = Controller::new(model.clone(), &mut buf, Settings::default()).unwrap();
        let mut buf2 = vec![0.0; workspace_len(model.dims())];
        let mut plain = Controller::new(model, &mut buf2, unfollowed).unwrap();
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
            "{spec}: {n} starts, the slowest in the goal's island after {longest} steps, {overrides} follower steps; without the follower {plain_missed} missed the bound, the slowest of the others after {plain_longest}"
        );
    }
}

/// The tube enters the launch check: on the specs with a disturbance the
/// stored level is `launch::level`'s; without the tube it is no lower;
/// with the tube inflated until it binds (every `ē` and `T` times
/// `INFLATE`, `κ`, quadratic in `ē`, times its square) it is lower on some edge and no higher on any, and states
/// sampled in the inflated level's set (boundary included) pass the
/// inflated checks along the corrected launch plan. Each part inflated
/// alone (the error boxes `ē`, the `κ`, the inputs' `T`) lowers some edge's
/// level too. The committed tubes alone do not bind (their levels are set
/// by `h_k` and the input box), so this is what shows each tightening is
/// checked at all.
#[test]
fn the_tube_tightens_launch_sets_and_approaches() {
    const INFLATE: f64 = 40.0;
    let samples = size("MPCBF_LAUNCH_SAMPLES", 16);
    let mut lowered_somewhere = false;
    for spec in ["double_integrator_robust", "van_der_pol_robust"] {
        if !selected(spec) {
            continue;
        }
        let c = compiled(spec);
        let l = &c.lowered;
        let model = c.model();
        let mut nominal = l.clone();
        nominal.tube = None;
        let mut inflated = l.clone();
        if let Some(t) = inflated.tube.as_mut() {
            for v in t.state.iter_mut().chain(&mut t.inputs).chain(&mut t.rows) {
                *v *= INFLATE;
            }
            // κ is quadratic in ē.
            for v in &mut t.safe {
                *v *= INFLATE * INFLATE;
            }
        }
        let (nx, nu, n) = (l.dims.nx, l.dims.nu, l.dims.horizon);
        let mut rng = Lcg(3);
        for (j, a) in c.graph.arrival.iter().enumerate() {
            let (Some(plan), Some(eps), Some(k)) = (&a.plan, a.launch, a.next) else {
                continue;
            };
            let name = l.fixed_point(j);
            assert_eq!(
                mpcbf_codegen::launch::level(l, j, k, plan),
                Some(eps),
                "{spec} {name}"
            );
            let free = mpcbf_codegen::launch::level(&nominal, j, k, plan);
            assert!(
                free.is_some_and(|f| f >= eps),
                "{spec} {name}: {free:?} < {eps}"
            );
            let Some(tight) = mpcbf_codegen::launch::level(&inflated, j, k, plan) else {
                lowered_somewhere = true;
                continue;
            };
            assert!(tight <= eps, "{spec} {name}: inflated {tight} > {eps}");
            lowered_somewhere |= tight < eps;
            let set = &l.sets[j];
            for i in 0..samples {
                let e = rng.in_ellipsoid(&set.p, tight, i);
                let mut x: Vec<f64> = plan.states[..nx]
                    .iter()
                    .zip(&e)
                    .map(|(c, e)| c + e)
                    .collect();
                for t in 0..n {
                    let (xp, up) = (
                        &plan.states[t * nx..(t + 1) * nx],
                        &plan.inputs[t * nu..(t + 1) * nu],
                    );
                    let u: Vec<f64> = (0..nu)
                        .map(|r| {
                            up[r]
                                + (0..nx)
                                    .map(|q| set.k[r * nx + q] * (x[q] - xp[q]))
                                    .sum::<f64>()
                        })
                        .collect();
                    assert!(
                        inputs_pass(&inflated, Some(t), &u),
                        "{spec} {name}: stage {t}"
                    );
                    let mut next = vec![0.0; nx];
                    model.step(&x, &u, &mut next);
                    x = next;
                    assert!(
                        state_passes(&model, &inflated, t + 1, &x),
                        "{spec} {name}: sample {i} stage {}",
                        t + 1
                    );
                }
                assert!(
                    model.h(k, &x) >= 0.0,
                    "{spec} {name}: sample {i} ends outside"
                );
            }
        }
    }
    if std::env::var("MPCBF_ARRIVAL_SPECS").is_err() {
        assert!(lowered_somewhere, "the inflated tube never binds");
    }
    // Each part alone.
    type Part = fn(&mut mpcbf_codegen::lower::TubeData) -> &mut Vec<f64>;
    let parts: [(&str, Part, f64); 3] = [
        ("error boxes", |t| &mut t.state, INFLATE),
        ("kappa", |t| &mut t.safe, INFLATE * INFLATE),
        ("input tightening", |t| &mut t.inputs, INFLATE),
    ];
    for (what, part, by) in parts {
        let mut lowered = false;
        for spec in ["double_integrator_robust", "van_der_pol_robust"] {
            let c = compiled(spec);
            let mut one = c.lowered.clone();
            if let Some(t) = one.tube.as_mut() {
                part(t).iter_mut().for_each(|v| *v *= by);
            }
            for (j, a) in c.graph.arrival.iter().enumerate() {
                let (Some(plan), Some(eps), Some(k)) = (&a.plan, a.launch, a.next) else {
                    continue;
                };
                let tight = mpcbf_codegen::launch::level(&one, j, k, plan);
                assert!(tight.is_none_or(|t| t <= eps), "{spec}: {what}");
                lowered |= tight.is_none_or(|t| t < eps);
            }
        }
        assert!(lowered, "the {what} inflated never bind");
    }
    // The approaches' radii: the steering rollouts' inputs are checked
    // with the tightening of every stage.
    let mut narrowed = false;
    for spec in ["double_integrator_robust", "van_der_pol_robust"] {
        let c = compiled(spec);
        let mut one = c.lowered.clone();
        if let Some(t) = one.tube.as_mut() {
            t.inputs.iter_mut().for_each(|v| *v *= INFLATE);
        }
        let nx = one.dims.nx;
        for (j, a) in c.graph.arrival.iter().enumerate() {
            let (Some(plan), Some(eps), Some(ap)) = (&a.plan, a.launch, &a.approach) else {
                continue;
            };
            let e = mpcbf_codegen::graph::LaunchPoint {
                point: plan.states[..nx].to_vec(),
                input: plan.point_input.clone(),
            };
            let tight = if one.map.is_some() {
                mpcbf_codegen::approach_poly::approach(&one, j, &e, eps)
            } else {
                mpcbf_codegen::approach::approach(&one, j, &e, eps)
            };
            let r = tight.map_or(0.0, |t| t.radius);
            assert!(r <= ap.radius, "{spec}: radius {r} > {}", ap.radius);
            narrowed |= r < ap.radius;
        }
    }
    assert!(
        narrowed,
        "the input tightening inflated never narrows an approach"
    );
}

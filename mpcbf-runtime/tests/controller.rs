//! The controller on a small hand-written model, with no generator and no
//! solver crate involved: every applied input comes from a plan that
//! re-rolls on the model to the plan's own states and keeps every
//! constraint, or from a fallback the status names.

use mpcbf_runtime::{
    BuildError, Controller, Cost, Dims, Model, SafeKind, Settings, Status, TerminalSet,
    workspace_len,
};

/// A double integrator sampled at 0.1 s, `|u| ≤ 1`, safe in the unit disc,
/// with one terminal set `{δᵀPδ ≤ 1}`, `P = 16·I` (radius 0.25) around the
/// origin and the local law `u = −x − 1.5 v`.
struct Disc;

const A: [f64; 4] = [1.0, 0.1, 0.0, 1.0];
const B: [f64; 2] = [0.005, 0.1];
const C: [f64; 2] = [0.0, 0.0];
const P: [f64; 4] = [16.0, 0.0, 0.0, 16.0];
const K: [f64; 2] = [-1.0, -1.5];

impl Model for Disc {
    type Kernels = mpcbf_runtime::ipm::Generic;
    fn dims(&self) -> Dims {
        Dims {
            nx: 2,
            nu: 1,
            horizon: 8,
            n_safe: 1,
            n_rows: 0,
            n_sets: 1,
            nonlinear: false,
            rate: true,
        }
    }
    fn a(&self) -> &[f64] {
        &A
    }
    fn b(&self) -> &[f64] {
        &B
    }
    fn c(&self) -> &[f64] {
        &C
    }
    fn u_lower(&self) -> &[f64] {
        &[-1.0]
    }
    fn u_upper(&self) -> &[f64] {
        &[1.0]
    }
    fn rows(&self) -> &[f64] {
        &[]
    }
    fn rows_rhs(&self) -> &[f64] {
        &[]
    }
    fn safe_kind(&self, _: usize) -> SafeKind {
        SafeKind::Concave
    }
    fn safe_values(&self, x: &[f64], g: &mut [f64]) {
        g[0] = 1.0 - x[0] * x[0] - x[1] * x[1];
    }
    fn safe_gradient(&self, _: usize, x: &[f64], grad: &mut [f64]) {
        grad[0] = -2.0 * x[0];
        grad[1] = -2.0 * x[1];
    }
    fn safe_hessian(&self, _: usize, _: &[f64], hess: &mut [f64]) {
        hess.copy_from_slice(&[-2.0, 0.0, 0.0, -2.0]);
    }
    fn terminal(&self, _: usize) -> TerminalSet<'_> {
        TerminalSet {
            center: &[0.0, 0.0],
            input: &[0.0],
            p: &P,
            k: &K,
        }
    }
    fn cost(&self) -> Cost<'_> {
        Cost {
            q: &[1.0, 0.0, 0.0, 1.0],
            r: &[0.1],
            s: &[0.0],
            p: &[10.0, 0.0, 0.0, 10.0],
            goal: &[0.0, 0.0],
            goal_input: &[0.0],
        }
    }
}

/// Re-rolls a plan's inputs on the model from its first state and checks
/// every condition the controller promises: the states agree with the
/// plan's (to 1e-12 absolute: the same operations), the inputs keep their
/// bounds, every state is safe and the last lies in the terminal set.
fn check_plan(m: &Disc, states: &[f64], inputs: &[f64]) {
    let n = m.dims().horizon;
    assert_eq!(states.len(), 2 * (n + 1));
    assert_eq!(inputs.len(), n);
    let mut x = [states[0], states[1]];
    for k in 0..n {
        let u = inputs[k];
        assert!((-1.0..=1.0).contains(&u), "u_{k} = {u}");
        let mut next = [0.0; 2];
        m.step(&x, &[u], &mut next);
        for i in 0..2 {
            assert!((next[i] - states[2 * (k + 1) + i]).abs() <= 1e-12);
        }
        let mut g = [0.0];
        m.safe_values(&next, &mut g);
        assert!(g[0] >= 0.0, "x_{} unsafe: {next:?}", k + 1);
        x = next;
    }
    assert!(m.h(0, &x) >= 0.0, "x_N = {x:?} is outside the terminal set");
}

fn storage() -> Vec<f64> {
    vec![0.0; workspace_len(Disc.dims())]
}

#[test]
fn a_reachable_set_gives_a_verified_plan_and_its_first_input() {
    let mut buf = storage();
    let mut c = Controller::new(Disc, &mut buf, Settings::default()).unwrap();
    let x = [0.3, 0.0];
    let mut u = [f64::NAN];
    let status = c.step(&x, &mut u);
    assert!(
        matches!(status, Status::Optimal { set: 0, iterations, robust: false } if iterations > 0),
        "{status:?}"
    );
    let plan = c.plan().expect("a verified plan is kept");
    check_plan(&Disc, plan.states, plan.inputs);
    assert_eq!(plan.states[..2], x);
    assert_eq!(
        u[0], plan.inputs[0],
        "the applied input is the plan's first"
    );
}

#[test]
fn closed_loop_stays_safe_and_converges() {
    let mut buf = storage();
    let mut c = Controller::new(Disc, &mut buf, Settings::default()).unwrap();
    let mut x = [0.4, -0.2];
    for step in 0..100 {
        let mut u = [0.0];
        let status = c.step(&x, &mut u);
        assert!(
            matches!(status, Status::Optimal { .. }),
            "step {step}: {status:?}"
        );
        check_plan(&Disc, c.plan().unwrap().states, c.plan().unwrap().inputs);
        let mut next = [0.0; 2];
        Disc.step(&x, &u, &mut next);
        x = next;
    }
    // The goal is the origin; a stabilizing MPC gets within 1e-3 in 10 s.
    assert!(x[0].hypot(x[1]) < 1e-3, "{x:?}");
}

#[test]
fn a_failed_solver_falls_back_to_the_shifted_plan_then_the_local_law() {
    let mut buf = storage();
    let mut c = Controller::new(Disc, &mut buf, Settings::default()).unwrap();
    let mut x = [0.3, 0.0];
    let mut u = [0.0];
    assert!(matches!(c.step(&x, &mut u), Status::Optimal { .. }));
    let planned = c.plan().unwrap().inputs[1];
    let mut next = [0.0; 2];
    Disc.step(&x, &u, &mut next);
    x = next;
    c.inject_solver_failure(true);
    let status = c.step(&x, &mut u);
    assert_eq!(
        status,
        Status::Fallback {
            steps_since_solve: 1,
            set: 0,
            robust: false
        }
    );
    assert_eq!(u[0], planned, "Theorem 1: the previous plan's next input");
    check_plan(&Disc, c.plan().unwrap().states, c.plan().unwrap().inputs);
    // Without a plan, a state inside the set gets the set's law.
    c.reset();
    let inside = [0.1, 0.0];
    let status = c.step(&inside, &mut u);
    assert_eq!(
        status,
        Status::BackupLaw {
            set: 0,
            robust: false
        }
    );
    assert!(
        (u[0] - (-0.1)).abs() <= 1e-15,
        "u = K x = −0.1, got {}",
        u[0]
    );
}

#[test]
fn bad_states_are_a_status_and_the_input_stays_in_bounds() {
    let mut buf = storage();
    let mut c = Controller::new(Disc, &mut buf, Settings::default()).unwrap();
    for x in [
        [f64::NAN, 0.0],
        [0.0, f64::INFINITY],
        [f64::NEG_INFINITY, f64::NAN],
    ] {
        let mut u = [f64::NAN];
        assert_eq!(c.step(&x, &mut u), Status::InvalidState);
        assert!((-1.0..=1.0).contains(&u[0]), "{u:?}");
    }
    let mut u = [0.0];
    assert_eq!(
        c.step(&[0.1], &mut u),
        Status::InvalidState,
        "a short state"
    );
    assert_eq!(
        c.filter(&[0.1, 0.0], &[f64::NAN], &mut u),
        Status::InvalidState,
        "a NaN reference"
    );
}

#[test]
fn the_filter_passes_a_safe_reference_and_bends_an_unsafe_one() {
    let mut buf = storage();
    let mut c = Controller::new(Disc, &mut buf, Settings::default()).unwrap();
    let x = [0.1, 0.0];
    let mut u = [0.0];
    let status = c.filter(&x, &[-0.05], &mut u);
    assert!(matches!(status, Status::Optimal { .. }), "{status:?}");
    // A small reference keeps every condition: the filter returns it, up to
    // the solver's tolerance and the 1e-4 regularization (tolerance 1e-3).
    assert!((u[0] + 0.05).abs() <= 1e-3, "{u:?}");
    // Moving out at 0.6, no plan that starts with u_0 ≥ 0.5 ends in the
    // set (its closest end is 0.27 from the center, the set's radius is
    // 0.25, computed offline by projected gradient), but braking does: the
    // filter must bend full throttle to below 0.5.
    c.reset();
    let x = [0.0, 0.6];
    let status = c.filter(&x, &[1.0], &mut u);
    assert!(matches!(status, Status::Optimal { .. }), "{status:?}");
    assert!(u[0] < 0.5, "{u:?}");
    check_plan(&Disc, c.plan().unwrap().states, c.plan().unwrap().inputs);
}

#[test]
fn a_short_workspace_is_an_error_not_a_panic() {
    let needed = workspace_len(Disc.dims());
    let mut buf = vec![0.0; needed - 1];
    assert_eq!(
        Controller::new(Disc, &mut buf, Settings::default()).err(),
        Some(BuildError::WorkspaceTooSmall { needed })
    );
}

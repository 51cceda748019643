//! Closed loops of the runtime controller on the interpreted model, with the
//! exact discretized model as the plant.

mod common;
use common::synthesized;
use mpcbf_dsl::Problem;
use mpcbf_runtime::{Controller, Model, Settings, Status, workspace_len};
use mpcbf_sim::Interpreted;
use rand::Rng;

fn load(name: &str) -> (Problem, Interpreted) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap();
    let path = root.join("specs").join(format!("{name}.mpcbf"));
    let p = mpcbf_dsl::compile(&std::fs::read_to_string(path).unwrap(), name).unwrap();
    let m = synthesized(p.clone()).model();
    (p, m)
}

/// One closed-loop run: the statuses, and the smallest safe-set margin over
/// every visited state.
struct Run {
    statuses: Vec<Status>,
    min_margin: f64,
    final_x: Vec<f64>,
}

fn run(
    p: &Problem,
    m: &Interpreted,
    x0: &[f64],
    steps: usize,
    u_ref: Option<&[f64]>,
    mut hook: impl FnMut(usize, &mut Controller<'_, Interpreted>),
) -> Run {
    let d = m.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
    let (lo, hi) = (p.u_lower(), p.u_upper());
    let mut x = x0.to_vec();
    let mut u = vec![0.0; d.nu];
    let mut next = vec![0.0; d.nx];
    let mut statuses = Vec::with_capacity(steps);
    let mut min_margin = f64::INFINITY;
    for k in 0..steps {
        hook(k, &mut c);
        let st = match u_ref {
            Some(r) => c.filter(&x, r, &mut u),
            None => c.step(&x, &mut u),
        };
        for i in 0..d.nu {
            assert!(
                u[i].is_finite() && u[i] >= lo[i] && u[i] <= hi[i],
                "step {k}: input {u:?} out of bounds ({st:?})"
            );
        }
        m.step(&x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
        min_margin = min_margin.min(p.safe_margin(&x));
        statuses.push(st);
    }
    Run {
        statuses,
        min_margin,
        final_x: x,
    }
}

fn certified(s: &Status) -> bool {
    matches!(
        s,
        Status::Optimal { .. } | Status::Fallback { .. } | Status::BackupLaw { .. }
    )
}

/// Paper Section IV: every scenario stays safe (margin ≥ 0 exactly, the
/// plant is the exact model), and once a plan is verified the controller
/// never needs the fallback again (recursive feasibility, Theorem 1).
#[test]
fn linear2d_scenarios_are_safe_and_recursively_feasible() {
    let (p, m) = load("linear2d");
    for sc in &p.scenarios {
        let r = run(&p, &m, &sc.x0, sc.steps, None, |_, _| {});
        assert!(
            r.min_margin >= 0.0,
            "{}: safe-set margin {}",
            sc.name,
            r.min_margin
        );
        let first = r
            .statuses
            .iter()
            .position(|s| matches!(s, Status::Optimal { .. }))
            .expect("certifies eventually");
        assert!(
            r.statuses[first..]
                .iter()
                .all(|s| matches!(s, Status::Optimal { .. })),
            "{}: lost the verified plan after step {first}: {:?}",
            sc.name,
            r.statuses[first..]
                .iter()
                .find(|s| !matches!(s, Status::Optimal { .. }))
        );
        // The goal (0.2, 0.6) is approached: within 0.05 after the run.
        let dist = ((r.final_x[0] - 0.2).powi(2) + (r.final_x[1] - 0.6).powi(2)).sqrt();
        assert!(dist < 0.05, "{}: ended at {:?}", sc.name, r.final_x);
    }
}

/// (0.75, −0.25) cannot reach any invariant set in N = 10 steps of 0.01 s:
/// the controller says so (NotCertified) and certifies once it can.
#[test]
fn linear2d_far_start_is_reported_not_certified_first() {
    let (p, m) = load("linear2d");
    let r = run(&p, &m, &[0.75, -0.25], 200, None, |_, _| {});
    assert!(
        matches!(r.statuses[0], Status::NotCertified { terminal_violation } if terminal_violation > 0.0)
    );
    assert!(
        r.statuses
            .iter()
            .any(|s| matches!(s, Status::Optimal { .. }))
    );
    assert!(r.min_margin >= 0.0);
}

/// Injected solver failures exercise Theorem 1's fallback: the shifted plan
/// with K_j appended is applied, its step counter grows, and the loop stays
/// safe; when the solver returns, so do optimal plans.
#[test]
fn injected_solver_failure_uses_the_shifted_plan() {
    let (p, m) = load("linear2d");
    let r = run(&p, &m, &[-0.2, -0.5], 120, None, |k, c| {
        c.inject_solver_failure((40..80).contains(&k))
    });
    assert!(r.min_margin >= 0.0);
    for (k, s) in r.statuses.iter().enumerate().take(80).skip(40) {
        match s {
            Status::Fallback {
                steps_since_solve, ..
            } => assert_eq!(*steps_since_solve, k - 39),
            other => panic!("step {k}: expected the fallback, got {other:?}"),
        }
    }
    assert!(matches!(r.statuses[80], Status::Optimal { .. }));
}

/// Without any plan and with the solver failing, a state inside an
/// invariant set gets that set's local law; outside every set, a bounded
/// best-effort input; a NaN state is reported and still gets a bounded input.
#[test]
fn backup_law_not_certified_and_invalid_state() {
    let (p, m) = load("linear2d");
    let d = m.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
    c.inject_solver_failure(true);
    let mut u = [0.0];
    assert_eq!(
        c.step(&[0.01, 0.0], &mut u),
        Status::BackupLaw {
            set: 1,
            robust: false
        }
    );
    assert!(u[0].abs() <= 1.0);
    assert!(matches!(
        c.step(&[0.75, -0.25], &mut u),
        Status::NotCertified { .. }
    ));
    assert!(u[0].abs() <= 1.0);
    assert_eq!(c.step(&[f64::NAN, 0.0], &mut u), Status::InvalidState);
    assert!(u[0].is_finite() && u[0].abs() <= 1.0);
    assert_eq!(c.step(&[f64::INFINITY, 0.0], &mut u), Status::InvalidState);
    let _ = p;
}

/// The planar double integrator: the controller steers around the obstacle
/// and the safety filter tames the reckless command, both without a single
/// safe-set violation.
#[test]
fn double_integrator_controller_and_filter_stay_safe() {
    let (p, m) = load("double_integrator");
    for sc in &p.scenarios {
        let r = run(
            &p,
            &m,
            &sc.x0,
            sc.steps,
            sc.reference_input.as_deref(),
            |_, _| {},
        );
        assert!(r.min_margin >= 0.0, "{}: margin {}", sc.name, r.min_margin);
        assert!(
            r.statuses.iter().all(certified),
            "{}: {:?}",
            sc.name,
            r.statuses.iter().find(|s| !certified(s))
        );
    }
}

/// `draws` random states, each near a random terminal set's center (each
/// coordinate within `spread / 2` of it) and paired with that set, keeping
/// those inside the safe set: instances whose terminal constraint is often,
/// but not always, reachable.
fn states_near_sets(
    p: &Problem,
    m: &Interpreted,
    seed: u64,
    spread: f64,
    draws: usize,
) -> Vec<(usize, Vec<f64>)> {
    let n_sets = m.dims().n_sets;
    let mut rng = mpcbf_sim::region::rng(seed);
    let mut rnd = move || rng.random::<f64>();
    let mut out = Vec::new();
    for _ in 0..draws {
        let j = (rnd() * n_sets as f64) as usize % n_sets;
        let center = m.terminal(j).center.to_vec();
        let x: Vec<f64> = center.iter().map(|c| c + (rnd() - 0.5) * spread).collect();
        if p.safe_margin(&x) > 0.0 {
            out.push((j, x));
        }
    }
    out
}

/// The online interior-point solver reaches the same optimum as Clarabel on
/// the identical convex subproblem (same data, same linearization), to
/// 1e-6 relative, on random states and terminal sets.
#[test]
fn subproblems_match_clarabel() {
    for name in ["linear2d", "double_integrator"] {
        let (p, m) = load(name);
        let d = m.dims();
        let mut buf = vec![0.0; workspace_len(d)];
        let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
        let mut compared = 0;
        for (j, x) in states_near_sets(&p, &m, 0x2545_f491_4f6c_dd1d, 0.3, 400) {
            c.reset();
            let Some(ours) = c.solve_subproblem(&x, j) else {
                continue;
            };
            let Some((theirs, _)) = mpcbf_sim::clarabel_oracle::solve(&m, &c.subproblem(), j)
            else {
                continue;
            };
            let rel = (ours - theirs).abs() / (1.0 + theirs.abs());
            assert!(
                rel <= 1e-6,
                "{name}: objective {ours} vs Clarabel {theirs} (relative {rel:.2e}) at x = {x:?}, set {j}"
            );
            compared += 1;
        }
        assert!(
            compared >= 30,
            "{name}: only {compared} instances were solved by both"
        );
    }
}

/// A subproblem the online solver stops as infeasible (its duals proved it,
/// `ipm::farkas`, or exploded) has no solution for Clarabel either, on the
/// identical data: random states around random sets, many of them out of
/// reach. Clarabel is the independent judge; the proof must never stop a
/// subproblem it can solve.
#[test]
fn subproblems_stopped_as_infeasible_are_infeasible_for_clarabel() {
    for (name, spread) in [("linear2d", 1.0), ("double_integrator", 3.0)] {
        let (p, m) = load(name);
        let d = m.dims();
        let mut buf = vec![0.0; workspace_len(d)];
        let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
        let (mut stopped, mut solved) = (0, 0);
        for (j, x) in states_near_sets(&p, &m, 0x9e37_79b9_7f4a_7c15, spread, 300) {
            c.reset();
            let ours = c.solve_subproblem(&x, j);
            if !c.last_infeasible() {
                solved += usize::from(ours.is_some());
                continue;
            }
            stopped += 1;
            let theirs = mpcbf_sim::clarabel_oracle::solve(&m, &c.subproblem(), j);
            assert!(
                theirs.is_none(),
                "{name}: stopped as infeasible after {} iterations, but Clarabel solves it \
                 (objective {:?}) at x = {x:?}, set {j}",
                c.last_iterations(),
                theirs.map(|t| t.0)
            );
        }
        // Both kinds occur, so the check is not vacuous either way.
        assert!(
            stopped >= 20 && solved >= 20,
            "{name}: {stopped} stopped as infeasible, {solved} solved"
        );
    }
}

/// Separate primal and dual steps in cold solves (`ipm::Settings::
/// split_cold`) are for speed only: over random states around random sets
/// of linear2d and the double integrator, every subproblem gets the same
/// verdict with and without them and the same objective (tolerance 1e-6,
/// relative: the solver stops at a 1e-7 relative gap), and the solved ones
/// take fewer iterations in all.
#[test]
fn split_cold_steps_solve_the_same_subproblems_in_fewer_iterations() {
    for (name, spread) in [("linear2d", 1.0), ("double_integrator", 3.0)] {
        let (p, m) = load(name);
        let d = m.dims();
        let joint_settings = {
            let mut s = Settings::default();
            s.solver.split_cold = false;
            s
        };
        let (mut buf_a, mut buf_b) = (vec![0.0; workspace_len(d)], vec![0.0; workspace_len(d)]);
        let mut split = Controller::new(m.clone(), &mut buf_a, Settings::default()).unwrap();
        let mut joint = Controller::new(m.clone(), &mut buf_b, joint_settings).unwrap();
        let (mut solved, mut its_split, mut its_joint) = (0, 0, 0);
        for (j, x) in states_near_sets(&p, &m, 0x2545_f491_4f6c_dd1d, spread, 300) {
            split.reset();
            joint.reset();
            let a = split.solve_subproblem(&x, j);
            let b = joint.solve_subproblem(&x, j);
            match (a, b) {
                (Some(a), Some(b)) => {
                    assert!(
                        (a - b).abs() <= 1e-6 * (1.0 + b.abs()),
                        "{name}: objectives {a} and {b} at x = {x:?}, set {j}"
                    );
                    solved += 1;
                    its_split += split.last_iterations();
                    its_joint += joint.last_iterations();
                }
                (None, None) => {}
                _ => panic!("{name}: split {a:?}, joint {b:?} at x = {x:?}, set {j}"),
            }
        }
        eprintln!("{name}: {solved} solved, {its_split} iterations split, {its_joint} joint");
        assert!(solved >= 20, "{name}: {solved} solved");
        assert!(
            its_split < its_joint,
            "{name}: {its_split} iterations with split steps, {its_joint} without"
        );
    }
}

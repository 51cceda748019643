//! Fault injection in the runtime: non-finite states, states outside the
//! safe set, the iteration cap hit at every step, a corrupted warm start,
//! and model mismatch. Through all of them every input is finite and inside
//! its bounds and the status says what happened; under the exact model the
//! state stays safe whenever a certified input (a verified plan, the
//! Theorem 1 fallback or a set's local law) was applied.

mod common;
use common::load;
use mpcbf_dsl::Problem;
use mpcbf_runtime::{Controller, Model, Settings, Status, workspace_len};
use mpcbf_sim::Interpreted;
use mpcbf_sim::{self as sim, Kind, Options};

fn certified(s: &Status) -> bool {
    matches!(
        s,
        Status::Optimal { .. } | Status::Fallback { .. } | Status::BackupLaw { .. }
    )
}

fn assert_bounded(p: &Problem, u: &[f64], what: &str) {
    for (i, v) in u.iter().enumerate() {
        assert!(
            v.is_finite() && *v >= p.u_lower()[i] && *v <= p.u_upper()[i],
            "{what}: input {u:?} not finite or out of bounds"
        );
    }
}

/// A closed loop on the exact model with a fault applied before each step;
/// returns the statuses. Panics if an input is out of bounds, or if a
/// certified input leads out of the safe set.
fn closed_loop(
    p: &Problem,
    m: &Interpreted,
    settings: Settings,
    x0: &[f64],
    steps: usize,
    mut fault: impl FnMut(usize, &mut Controller<'_, Interpreted>, &mut Vec<f64>),
) -> Vec<Status> {
    let d = m.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, settings).unwrap();
    let (mut x, mut u, mut next) = (x0.to_vec(), vec![0.0; d.nu], vec![0.0; d.nx]);
    let mut out = Vec::new();
    for k in 0..steps {
        let mut measured = x.clone();
        fault(k, &mut c, &mut measured);
        let st = c.step(&measured, &mut u);
        assert_bounded(p, &u, &format!("step {k} ({st:?})"));
        let honest = measured == x;
        m.step(&x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
        // Theorems 1 and 2: a certified input, computed from the true
        // state of the exact model, keeps the state safe.
        if honest && certified(&st) {
            assert!(
                p.safe_margin(&x) >= 0.0,
                "step {k}: {st:?} led out of the safe set to {x:?}"
            );
        }
        out.push(st);
    }
    out
}

/// NaN and infinite measurements: `InvalidState`, a bounded input, and the
/// plan is kept, so the loop resumes certified once the sensor recovers.
#[test]
fn non_finite_states_are_reported_and_bounded() {
    let compiled = load("linear2d");
    let (p, _cert) = (&compiled.problem, &compiled.certificate);
    let m = compiled.model();
    let start = p.scenarios[0].x0.clone();
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    let statuses = closed_loop(p, &m, Settings::default(), &start, 60, |k, _, x| {
        if (20..30).contains(&k) {
            x[k % 2] = bad[k % 3];
        }
    });
    for (k, s) in statuses.iter().enumerate() {
        if (20..30).contains(&k) {
            assert_eq!(*s, Status::InvalidState, "step {k}");
        }
    }
    assert!(
        statuses[30..].iter().all(certified),
        "{:?}",
        &statuses[30..]
    );
}

/// A state outside the safe set (a sensor glitch, or a plant that was
/// pushed out): no plan can be certified, the input is bounded, the status
/// says `NotCertified`, and control resumes once the state is safe again.
#[test]
fn states_outside_the_safe_set_are_not_certified() {
    let compiled = load("linear2d");
    let (p, _cert) = (&compiled.problem, &compiled.certificate);
    let m = compiled.model();
    let d = m.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
    let mut u = vec![0.0; d.nu];
    for x in [
        [-0.4, 0.4],
        [0.3, -0.3],
        [1.2, 0.0],
        [0.0, -3.0],
        [1e6, -1e6],
    ] {
        assert!(p.safe_margin(&x) < 0.0);
        let st = c.step(&x, &mut u);
        assert!(matches!(st, Status::NotCertified { .. }), "{x:?}: {st:?}");
        if let Status::NotCertified { terminal_violation } = st {
            assert!(!terminal_violation.is_nan());
        }
        assert_bounded(p, &u, &format!("{x:?}"));
    }
    let st = c.step(&p.scenarios[0].x0, &mut u);
    assert!(matches!(st, Status::Optimal { .. }), "{st:?}");
}

/// The interior point capped at one iteration every step: the plans are
/// unconverged, but each is verified on the exact model before use (one
/// Newton step from the shifted plan usually verifies), so the loop stays
/// safe; where a plan fails, the fallback or a set's law steps in.
#[test]
fn iteration_cap_hit_at_every_step_stays_safe() {
    let compiled = load("linear2d");
    let (p, cert) = (&compiled.problem, &compiled.certificate);
    let m = compiled.model();
    let d = m.dims();
    let mut settings = Settings::default();
    settings.solver.max_iter = 1;
    let cap = settings.solver.max_iter * (d.n_sets * settings.scp_iters);
    // From inside C_1 (certified from the first step) and from start_c,
    // which no set is reachable from at first.
    for x0 in [cert.get().sets[0].center.clone(), p.scenarios[2].x0.clone()] {
        let statuses = closed_loop(p, &m, settings, &x0, 200, |_, _, _| {});
        for s in &statuses {
            if let Status::Optimal { iterations, .. } = s {
                assert!(*iterations <= cap, "{s:?}: more than {cap} iterations");
            }
        }
        assert!(
            statuses.iter().filter(|s| certified(s)).count() > 150,
            "{statuses:?}"
        );
    }
}

/// A corrupted plan (the warm start and the fallback's source) with NaN,
/// infinities or huge values is never applied: the next step re-plans or
/// falls back to a set's law, with bounded inputs and the loop safe.
#[test]
fn corrupted_warm_start_is_never_applied() {
    let compiled = load("linear2d");
    let (p, cert) = (&compiled.problem, &compiled.certificate);
    let m = compiled.model();
    let x0 = cert.get().sets[0].center.clone();
    for value in [f64::NAN, f64::INFINITY, -1e300, 1e3] {
        let statuses = closed_loop(p, &m, Settings::default(), &x0, 80, |k, c, _| {
            if k % 10 == 5 {
                c.inject_plan_corruption(value);
            }
        });
        assert!(statuses.iter().all(certified), "{value}: {statuses:?}");
    }
    // With the solver failing too, the corrupted plan cannot be shifted
    // into a fallback: the set's law takes over, still certified.
    let statuses = closed_loop(p, &m, Settings::default(), &x0, 40, |k, c, _| {
        if k == 10 {
            c.inject_solver_failure(true);
            c.inject_plan_corruption(f64::NAN);
        }
    });
    assert!(
        statuses[11..]
            .iter()
            .all(|s| matches!(s, Status::BackupLaw { .. })),
        "{:?}",
        &statuses[10..]
    );
}

/// Model mismatch: a disturbance added to the plant every step. The theory
/// promises nothing here; the controller must still return bounded inputs
/// and report honestly (a disturbed state makes the shifted plan fail its
/// verification from the actual state, so `Fallback` cannot hide it).
#[test]
fn model_mismatch_is_reported_not_hidden() {
    for name in ["linear2d", "double_integrator"] {
        let compiled = load(name);
        let (p, _cert) = (&compiled.problem, &compiled.certificate);
        for d in [1e-3, 1e-2] {
            for start in sim::scenarios(p) {
                let opts = Options {
                    disturbance: d,
                    seed: 7,
                    ..Options::default()
                };
                let (r, t) = sim::run(&compiled, Kind::Mpcbf, &start, &opts);
                assert_eq!(r.disturbance, d);
                for u in &t.inputs {
                    assert_bounded(p, u, &format!("{name}/{} d = {d}", start.label));
                }
                assert!(t.states.iter().all(|x| x.iter().all(|v| v.is_finite())));
                assert_eq!(r.statuses.invalid_state, 0);
            }
        }
    }
    // The same run without the disturbance is the exact-model run.
    let compiled = load("linear2d");
    let (p, _cert) = (&compiled.problem, &compiled.certificate);
    let start = sim::scenarios(p).remove(0);
    let (exact, _) = sim::run(&compiled, Kind::Mpcbf, &start, &Options::default());
    let (zero, _) = sim::run(
        &compiled,
        Kind::Mpcbf,
        &start,
        &Options {
            disturbance: 0.0,
            seed: 99,
            ..Options::default()
        },
    );
    assert_eq!(exact.final_state, zero.final_state);
    let (disturbed, _) = sim::run(
        &compiled,
        Kind::Mpcbf,
        &start,
        &Options {
            disturbance: 1e-2,
            ..Options::default()
        },
    );
    assert_ne!(exact.final_state, disturbed.final_state);
}

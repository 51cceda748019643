//! Polynomial specs in closed loop (docs/runtime.md, "Polynomial
//! dynamics"): every scenario is safe under the discrete-time model the
//! certificate covers, recursively feasible after the first verified plan,
//! the fallback and the polynomial local laws take over when the solver
//! fails, and the continuous-time plant (RK4) is simulated with its gap to
//! the model reported (the paper's Remark 1).

mod common;
use common::load;
use mpcbf_runtime::{Controller, Model, Settings, Status, Switches, workspace_len};
use mpcbf_sim::closed_loop::{ContinuousPlant, Plant, check_plant};
use mpcbf_sim::{self as sim, Kind, Options};

const SPECS: [&str; 2] = ["van_der_pol", "rigid_body"];

fn certified(s: &Status) -> bool {
    matches!(
        s,
        Status::Optimal { .. } | Status::Fallback { .. } | Status::BackupLaw { .. }
    )
}

/// Every scenario, MPCBF and its filter: no violation (an exact check,
/// margin ≥ 0), every input within its bounds, and once a plan has been
/// verified every later step is a verified plan or the Theorem 1 fallback
/// (recursive feasibility).
#[test]
fn every_scenario_is_safe_and_recursively_feasible() {
    for name in SPECS {
        let compiled = load(name);
        let (p, _cert) = (&compiled.problem, &compiled.certificate);
        for start in sim::scenarios(p) {
            for kind in [Kind::Mpcbf, Kind::Classic, Kind::Cbf] {
                let (r, t) = sim::run(&compiled, kind, &start, &Options::default());
                assert_eq!(
                    r.violations, 0,
                    "{name}/{}/{}: {r:?}",
                    start.label, r.controller
                );
                for u in &t.inputs {
                    for (i, v) in u.iter().enumerate() {
                        assert!(
                            *v >= p.u_lower()[i] && *v <= p.u_upper()[i],
                            "{name}: {u:?}"
                        );
                    }
                }
                if kind != Kind::Mpcbf {
                    continue;
                }
                let first = t
                    .statuses
                    .iter()
                    .position(|s| matches!(s, Status::Optimal { .. }))
                    .unwrap_or_else(|| panic!("{name}/{}: no verified plan", start.label));
                for (k, s) in t.statuses.iter().enumerate().skip(first) {
                    assert!(
                        matches!(s, Status::Optimal { .. } | Status::Fallback { .. }),
                        "{name}/{}: step {k} is {s:?} after the first verified plan",
                        start.label
                    );
                }
            }
        }
        // The goal of the Van der Pol spec is reached from every scenario.
        if name == "van_der_pol" {
            for start in sim::scenarios(p) {
                let (r, _) = sim::run(&compiled, Kind::Mpcbf, &start, &Options::default());
                assert!(r.goal_reached_at.is_some(), "{}: {r:?}", start.label);
            }
        }
    }
}

/// The solver fails from step 30 on: the shifted plan carries the loop
/// (Theorem 1, every step `Fallback`), its tail filled by the set's local
/// law (polynomial for Van der Pol), so that after N steps the input
/// applied is the law itself at the state. Every input is certified and the
/// state stays safe. The route follower is off: in an island with an
/// arrival bound it would take these steps instead (its own steps are
/// checked in `mpcbf-codegen/tests/arrival.rs`).
#[test]
fn solver_failure_falls_back_to_the_polynomial_laws() {
    for name in SPECS {
        let compiled = load(name);
        let (p, _cert) = (&compiled.problem, &compiled.certificate);
        let m = compiled.model();
        let d = m.dims();
        let mut buf = vec![0.0; workspace_len(d)];
        let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
        c.set_switches(Switches {
            follow: false,
            ..Switches::FIRMWARE
        });
        let (mut x, mut u, mut next) =
            (p.scenarios[0].x0.clone(), vec![0.0; d.nu], vec![0.0; d.nx]);
        let mut law = vec![0.0; d.nu];
        for k in 0..120 {
            if k == 30 {
                c.inject_solver_failure(true);
            }
            let st = c.step(&x, &mut u);
            if k >= 30 {
                let Status::Fallback { set, .. } = st else {
                    panic!("{name}: step {k}: {st:?}");
                };
                if k >= 30 + d.horizon {
                    m.local_law(set, &x, &mut law);
                    // The plan's tail was computed by the same law at the
                    // same (exactly predicted) states.
                    for (a, b) in u.iter().zip(&law) {
                        assert!(
                            (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
                            "{name}: step {k}: {u:?} vs the law {law:?}"
                        );
                    }
                }
            }
            m.step(&x, &u, &mut next);
            std::mem::swap(&mut x, &mut next);
            assert!(certified(&st), "{name}: step {k}: {st:?}");
            assert!(
                p.safe_margin(&x) >= 0.0,
                "{name}: step {k} left the safe set"
            );
        }
    }
}

/// With the solver failing and the plan corrupted, nothing can be shifted:
/// a set's local law takes over directly (`BackupLaw`), certified. The
/// route follower is off: in the goal's island it would steer with the
/// goal's law itself (`Status::Follower`), and this is the fallback
/// ladder's test.
#[test]
fn a_corrupted_plan_hands_over_to_the_local_law() {
    let compiled = load("van_der_pol");
    let (p, _cert) = (&compiled.problem, &compiled.certificate);
    let m = compiled.model();
    let d = m.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
    c.set_switches(Switches {
        follow: false,
        ..Switches::FIRMWARE
    });
    let (mut x, mut u, mut next) = (p.scenarios[0].x0.clone(), vec![0.0; d.nu], vec![0.0; d.nx]);
    for k in 0..150 {
        if k == 140 {
            c.inject_solver_failure(true);
            c.inject_plan_corruption(f64::NAN);
        }
        let st = c.step(&x, &mut u);
        if k >= 140 {
            assert!(matches!(st, Status::BackupLaw { .. }), "step {k}: {st:?}");
        }
        m.step(&x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
        assert!(p.safe_margin(&x) >= 0.0);
    }
}

/// The Van der Pol sets hold polynomial laws: applied alone from points of
/// their set, the law keeps the exact map in the set (its certificate's
/// claim, checked here on the runtime's own `local_law`).
#[test]
fn polynomial_local_laws_keep_their_sets() {
    let compiled = load("van_der_pol");
    let (_p, _cert) = (&compiled.problem, &compiled.certificate);
    let m = compiled.model();
    let d = m.dims();
    let mut rng = sim::region::rng(3);
    let (mut u, mut next) = (vec![0.0; d.nu], vec![0.0; d.nx]);
    use rand::Rng;
    for j in 0..d.n_sets {
        let set = m.terminal(j);
        let mut inside = 0;
        for _ in 0..2000 {
            let x: Vec<f64> = set
                .center
                .iter()
                .map(|c| c + rng.random_range(-1.0..1.0))
                .collect();
            if m.h(j, &x) < 0.0 {
                continue;
            }
            inside += 1;
            m.local_law(j, &x, &mut u);
            m.step(&x, &u, &mut next);
            // Tolerance: one map evaluation in f64 around values of order 1.
            assert!(m.h(j, &next) >= -1e-12, "set {j}: {x:?} → {next:?}");
        }
        assert!(inside > 100, "set {j}: {inside} samples inside");
    }
}

/// The continuous plant: RK4 on the written field, with the gap to the
/// model reported. For Van der Pol (Euler) the gap is real; for linear2d
/// (zero-order hold, exact for held inputs) it is RK4's own error, below
/// 1e-12. Discrete-time specs have no continuous plant.
#[test]
fn the_continuous_plant_reports_its_gap_to_the_model() {
    let plant = Plant::Continuous { substeps: 20 };
    let opts = Options {
        plant,
        ..Options::default()
    };
    let compiled = load("van_der_pol");
    let (p, _cert) = (&compiled.problem, &compiled.certificate);
    for start in sim::scenarios(p) {
        let (r, _) = sim::run(&compiled, Kind::Mpcbf, &start, &opts);
        assert_eq!(r.plant, "continuous");
        assert!(
            r.plant_gap > 1e-6 && r.plant_gap < 1e-1,
            "{}: gap {}",
            start.label,
            r.plant_gap
        );
    }
    let compiled = load("linear2d");
    let (p, _cert) = (&compiled.problem, &compiled.certificate);
    let (r, _) = sim::run(&compiled, Kind::Mpcbf, &sim::scenarios(p)[0], &opts);
    assert!(r.plant_gap < 1e-12, "linear2d: gap {}", r.plant_gap);
    // RK4 converges at order 4: halving the substep cuts one sample's
    // error against a fine reference by about 16.
    let x = [0.9, -0.4];
    let vdp = p_vdp();
    let rk4 = ContinuousPlant::of(&vdp).unwrap();
    let fine = rk4.step(&x, &[0.3], 2000);
    let e = |k: usize| -> f64 {
        let y = rk4.step(&x, &[0.3], k);
        y.iter()
            .zip(&fine)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    let ratio = e(2) / e(4);
    assert!((10.0..25.0).contains(&ratio), "RK4 error ratio {ratio}");
    // A spec written in discrete time has no continuous plant.
    let src = "system d\nstates x\ninputs u\ndynamics polynomial discrete {\n  x+ = 0.5*x + 0.1*u\n}\n\
               safe_set { x^2 <= 1 }\ninput_constraints { -1 <= u <= 1 }\n\
               fixed_points { origin = [0] }\nmpc {\n  horizon = 5\n  goal = origin\n}\n";
    let discrete = mpcbf_dsl::compile(src, "d.mpcbf").unwrap();
    assert_eq!(
        check_plant(&discrete, plant),
        Err(mpcbf_sim::closed_loop::PlantError::DiscreteTime)
    );
    assert_eq!(
        ContinuousPlant::of(&discrete).unwrap_err(),
        mpcbf_sim::closed_loop::PlantError::DiscreteTime
    );
    assert!(check_plant(p, Plant::Continuous { substeps: 0 }).is_err());
}

fn p_vdp() -> mpcbf_dsl::Problem {
    load("van_der_pol").problem
}

/// The region-of-attraction map and Monte Carlo on a polynomial spec
/// (small sizes): MPCBF never leaves the safe set from a safe start, and
/// no certified input is followed by a violation.
#[test]
fn roa_and_monte_carlo_run_on_polynomial_specs() {
    let compiled = load("van_der_pol");
    let (_p, _cert) = (&compiled.problem, &compiled.certificate);
    let roa = sim::roa::map(&compiled, 5, 60, &Options::default(), &|_, _| {});
    let mpcbf = roa
        .controllers
        .iter()
        .find(|r| r.controller == "mpcbf")
        .unwrap();
    assert_eq!(mpcbf.violated, 0, "{mpcbf:?}");
    assert!(mpcbf.reached + mpcbf.safe > 0, "{mpcbf:?}");
    let mc = sim::montecarlo::run_many(&compiled, 40, 5, 60, &Options::default(), &|_, _| {});
    assert_eq!(mc.violations_under_certified_inputs, 0);
    assert_eq!(mc.violations, 0);
    assert_eq!(mc.runs, 40);
    assert!(
        mc.runs_with_a_verified_plan >= 35,
        "{}",
        mc.runs_with_a_verified_plan
    );
}

/// Non-finite measurements and states outside the safe set on a polynomial
/// controller: `InvalidState` and `NotCertified`, a bounded finite input,
/// and certified control again once the measurement is sane.
#[test]
fn bad_measurements_are_reported_on_a_polynomial_controller() {
    let compiled = load("van_der_pol");
    let (p, _cert) = (&compiled.problem, &compiled.certificate);
    let m = compiled.model();
    let d = m.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
    let mut u = vec![0.0; d.nu];
    let x0 = p.scenarios[0].x0.clone();
    assert!(matches!(c.step(&x0, &mut u), Status::Optimal { .. }));
    for bad in [[f64::NAN, 0.0], [0.0, f64::INFINITY]] {
        assert_eq!(c.step(&bad, &mut u), Status::InvalidState);
        assert!(u.iter().all(|v| v.is_finite() && v.abs() <= 2.0), "{u:?}");
    }
    let outside = [1.6, 0.0];
    assert!(p.safe_margin(&outside) < 0.0);
    assert!(matches!(
        c.step(&outside, &mut u),
        Status::NotCertified { .. }
    ));
    assert!(u.iter().all(|v| v.is_finite() && v.abs() <= 2.0), "{u:?}");
    assert!(certified(&c.step(&x0, &mut u)));
}

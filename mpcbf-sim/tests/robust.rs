//! Bounded disturbances (docs/robust.md): controllers of specs with a
//! `disturbance` section stay safe for every disturbance in the declared
//! box, drawn at random or by an adversary; the nominal controller under
//! the same disturbance does not, so the checks can fail.
//!
//! `MPCBF_ROBUST_RUNS` sets the Monte Carlo size (default 1000 runs per
//! spec and draw, and 200 on the continuous plant, whose 10 ms spec plans
//! 50 steps ahead; `MPCBF_ROBUST_RUNS=1000` is the full size there).

mod common;

use common::load;
use mpcbf_runtime::{Controller, Model, Settings, Status, Switches, workspace_len};
use mpcbf_sim::closed_loop::{Draw, Kind, Options, run};
use mpcbf_sim::montecarlo;

fn runs() -> usize {
    std::env::var("MPCBF_ROBUST_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

fn continuous_runs() -> usize {
    std::env::var("MPCBF_ROBUST_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200)
}

fn spec_draw(draw: Draw) -> Options {
    Options {
        from_spec: true,
        draw,
        ..Options::default()
    }
}

/// Monte Carlo from random safe starts, every step disturbed from the
/// declared box, uniformly and by the greedy adversary: not one unsafe
/// state after a certified input (exact: margin ≥ 0, no tolerance), and
/// every certified input says it is robust.
#[test]
fn no_violation_under_certified_inputs_for_any_draw() {
    for (name, steps) in [
        ("linear2d_robust", 150),
        ("double_integrator_robust", 60),
        ("van_der_pol_robust", 150),
    ] {
        let compiled = load(name);
        let (_p, _cert) = (&compiled.problem, &compiled.certificate);
        for draw in [Draw::Uniform, Draw::Adversarial] {
            let mc =
                montecarlo::run_many(&compiled, runs(), 7, steps, &spec_draw(draw), &|_, _| {});
            assert_eq!(mc.runs, runs(), "{name}: safe starts were found");
            assert_eq!(
                mc.violations_under_certified_inputs,
                0,
                "{name}, {} draws: unsafe states after certified inputs",
                draw.name()
            );
            assert!(
                mc.runs_with_a_verified_plan * 2 > mc.runs,
                "{name}: most runs certify ({} of {})",
                mc.runs_with_a_verified_plan,
                mc.runs
            );
        }
    }
}

/// The same disturbance, adversarial, on the spec's scenarios and 40 random
/// safe starts (150 steps): the nominal MPCBF (same sets, no tube) leaves
/// the safe set right after inputs it calls certified, while the robust one
/// never leaves it.
#[test]
fn the_nominal_controller_violates_where_the_robust_one_does_not() {
    for name in ["linear2d_robust", "double_integrator_robust"] {
        let compiled = load(name);
        let (p, _cert) = (&compiled.problem, &compiled.certificate);
        let opts = spec_draw(Draw::Adversarial);
        let mut nominal_violations = 0;
        let bounds = mpcbf_sim::region::bounds(p, &compiled.certificate);
        let random = mpcbf_sim::region::random_safe_starts(p, &bounds, 40, 3)
            .into_iter()
            .enumerate()
            .map(|(i, x0)| mpcbf_sim::Start {
                label: format!("random{i}"),
                x0,
                mode: mpcbf_dsl::problem::Mode::Controller,
                u_ref: None,
                steps: 150,
                steering: Default::default(),
            });
        for start in mpcbf_sim::scenarios(p).into_iter().chain(random) {
            let (robust, trace) = run(&compiled, Kind::Mpcbf, &start, &opts);
            // A scenario starts where a plan verifies; a random start may
            // not, and only certified inputs carry the guarantee.
            if !start.label.starts_with("random") {
                assert_eq!(robust.violations, 0, "{name} {}: robust MPCBF", start.label);
            }
            let certified_unsafe = trace
                .statuses
                .iter()
                .zip(&trace.margins[1..])
                .filter(|(s, m)| s.is_certified() && (m.is_nan() || **m < 0.0))
                .count();
            assert_eq!(certified_unsafe, 0, "{name} {}: robust MPCBF", start.label);
            assert!(
                trace
                    .statuses
                    .iter()
                    .filter(|s| s.is_certified())
                    .all(|s| s.is_robust()),
                "{name}: a certified robust status"
            );
            let (nominal, trace) = run(&compiled, Kind::MpcbfNominal, &start, &opts);
            assert!(trace.statuses.iter().all(|s| !s.is_robust()));
            // Unsafe states right after a certified (nominal) input.
            nominal_violations += trace
                .statuses
                .iter()
                .zip(&trace.margins[1..])
                .filter(|(s, m)| s.is_certified() && (m.is_nan() || **m < 0.0))
                .count();
            let w = p.disturbance.as_ref().unwrap().half_width();
            assert_eq!(nominal.disturbance, w.iter().copied().fold(0.0, f64::max));
        }
        assert!(
            nominal_violations > 0,
            "{name}: the nominal controller stayed safe, so this test could not fail"
        );
    }
}

/// Polynomial dynamics: the Van der Pol controller certified for its Euler
/// model, under the robust spec's box (±2·10⁻³) drawn by the same
/// adversary, leaves the safe set right after inputs it calls certified
/// (300 random starts, 300 steps), where the robust spec's controller never
/// does (the first test). The robust spec's own sets with the tube switched
/// off (`mpcbf-nominal`) stayed safe after certified inputs from its three
/// scenarios and 200 random starts (150 steps each, measured once):
/// they sit further from the constraints than the nominal spec's.
#[test]
fn the_nominal_polynomial_controller_violates_under_the_adversary() {
    let robust = load("van_der_pol_robust");
    let w = robust.problem.disturbance.as_ref().unwrap().half_width();
    let opts = Options {
        disturbance: w.iter().copied().fold(0.0, f64::max),
        draw: Draw::Adversarial,
        ..Options::default()
    };
    assert!(w.iter().all(|m| *m == opts.disturbance), "a cube");
    let mc = montecarlo::run_many(&load("van_der_pol"), 300, 7, 300, &opts, &|_, _| {});
    assert!(
        mc.violations_under_certified_inputs > 0,
        "the nominal controller stayed safe, so the robust check could not fail"
    );
}

/// Theorem 1 made robust: with every solve failing from step 40 on, the
/// shifted plan, corrected by the tube gain for the measured drift, is
/// verified and applied step after step under the adversary, and the state
/// stays safe, for as long as the solver stays down: the shifted plan of a
/// shifted plan is again feasible. The route follower is off here: with it
/// on, its own plans take over (the next test).
#[test]
fn the_corrected_shift_survives_the_adversary() {
    let switches = Switches {
        follow: false,
        ..Switches::FIRMWARE
    };
    for name in ROBUST {
        let down = solver_down_under_adversary(name, switches, |st| {
            // The candidate of a candidate is again feasible, so the
            // fallback never runs out.
            matches!(st, Status::Fallback { robust: true, .. })
        });
        assert_eq!(down, 80, "{name}");
    }
}

/// The same with the route follower on (the default): where an island has
/// an arrival bound, its plans (a law's rollout, a launch, a shift) take
/// over from the corrected shift, and they are verified against the same
/// tube, so every step is certified and robust and every state safe under
/// the adversary. Not vacuous: the follower acts on some spec.
#[test]
fn the_follower_survives_the_adversary() {
    let mut followed = 0;
    for name in ROBUST {
        solver_down_under_adversary(name, Switches::FIRMWARE, |st| {
            followed += usize::from(matches!(st, Status::Follower { .. }));
            matches!(
                st,
                Status::Fallback { robust: true, .. } | Status::Follower { robust: true, .. }
            )
        });
    }
    assert!(followed > 0, "the follower never acted");
}

/// The robust specs whose first scenario starts where a plan verifies.
const ROBUST: [&str; 3] = [
    "linear2d_robust",
    "double_integrator_robust",
    "van_der_pol_robust",
];

/// Runs `name`'s first scenario for 120 steps under the greedy adversary
/// (each step the vertex of `W` that leaves the least safe margin), every
/// solve failing from step 40 on; asserts `ok` of every status from then
/// on and a safe state after every certified input. The steps checked.
fn solver_down_under_adversary(
    name: &str,
    switches: Switches,
    mut ok: impl FnMut(Status) -> bool,
) -> usize {
    let compiled = load(name);
    let p = &compiled.problem;
    let m = compiled.model();
    let d = m.dims();
    let w = p.disturbance.clone().unwrap();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
    c.set_switches(switches);
    let mut x = p.scenarios[0].x0.clone();
    let (mut u, mut next, mut cand) = (vec![0.0; d.nu], vec![0.0; d.nx], vec![0.0; d.nx]);
    let mut checked = 0;
    for k in 0..120 {
        c.inject_solver_failure(k >= 40);
        let st = c.step(&x, &mut u);
        if k >= 40 {
            assert!(ok(st), "{name} step {k}: {st:?}");
            checked += 1;
        }
        m.step(&x, &u, &mut next);
        let mut worst = f64::INFINITY;
        let mut pick = next.clone();
        for bits in 0..(1usize << d.nx) {
            for i in 0..d.nx {
                cand[i] = next[i]
                    + if bits >> i & 1 == 1 {
                        w.upper[i]
                    } else {
                        w.lower[i]
                    };
            }
            let margin = p.safe_margin(&cand);
            if margin < worst {
                worst = margin;
                pick.copy_from_slice(&cand);
            }
        }
        x.copy_from_slice(&pick);
        if st.is_certified() {
            assert!(
                p.safe_margin(&x) >= 0.0,
                "{name} step {k}: unsafe after {st:?}"
            );
        }
    }
    checked
}

/// `plant = continuous` (docs/robust.md, "The sampled continuous plant"):
/// Monte Carlo from random safe starts on the RK4 plant (20 substeps per
/// 10 ms sample, the input held), 300 steps (200 runs by default, see the
/// top): not one unsafe sample after a certified input, and not one unsafe
/// substep between samples whose input was certified and whose start was
/// covered (reached by a certified input, or in an island; exact:
/// margin ≥ 0). The run says the certificate covers this plant, and says
/// it does not for the spec that certifies its Euler model.
#[test]
fn the_continuous_plant_stays_safe_at_and_between_samples() {
    let opts = Options {
        plant: mpcbf_sim::Plant::Continuous { substeps: 20 },
        ..Options::default()
    };
    let compiled = load("van_der_pol_continuous");
    let mc = montecarlo::run_many(&compiled, continuous_runs(), 11, 300, &opts, &|_, _| {});
    assert_eq!(mc.runs, continuous_runs());
    assert!(mc.plant_certified);
    assert_eq!(mc.violations_under_certified_inputs, 0, "at the samples");
    assert_eq!(
        mc.violations_between_samples_under_certified_inputs, 0,
        "between the samples"
    );
    assert!(
        mc.runs_with_a_verified_plan * 2 > mc.runs,
        "most runs certify ({} of {})",
        mc.runs_with_a_verified_plan,
        mc.runs
    );
    let model_only = montecarlo::run_many(&load("van_der_pol"), 2, 11, 20, &opts, &|_, _| {});
    assert!(!model_only.plant_certified);
}

/// The lab's nominal baseline plans with the model's own input box: the
/// tube's room on the inputs (`T_k`) is the robust controller's alone, and
/// switching the tube off after the controller is built gives the whole box
/// back (compare's `mpcbf-nominal` runs so). Exact: the bounds are copied.
#[test]
fn switching_the_tube_off_gives_the_inputs_their_whole_box() {
    let mut with_room = 0;
    for name in ROBUST {
        let compiled = load(name);
        let m = compiled.model();
        let d = m.dims();
        let mut buf = vec![0.0; workspace_len(d)];
        let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
        let x = compiled.problem.scenarios[0].x0.clone();
        let lo = m.u_lower().to_vec();
        c.solve_subproblem(&x, 0);
        let robust = c.subproblem().lower.to_vec();
        c.set_switches(Switches {
            robust: false,
            ..Switches::FIRMWARE
        });
        c.solve_subproblem(&x, 0);
        let nominal = c.subproblem().lower.to_vec();
        assert_eq!(nominal.len(), d.horizon * d.nu, "{name}");
        for (k, v) in nominal.iter().enumerate() {
            assert_eq!(*v, lo[k % d.nu], "{name}: input bound {k}");
        }
        // Where the tube keeps room on an input, the robust box is tighter.
        let room = m.tube().expect("a robust spec has a tube").inputs;
        for (k, t) in room.iter().enumerate() {
            assert_eq!(
                robust[k],
                lo[k % d.nu] + t,
                "{name}: robust input bound {k}"
            );
        }
        with_room += usize::from(room.iter().any(|t| *t > 0.0));
        c.set_switches(Switches::FIRMWARE);
        c.solve_subproblem(&x, 0);
        assert_eq!(c.subproblem().lower, &robust[..], "{name}: back on");
    }
    // Else the test could not tell the two boxes apart.
    assert!(with_room > 0, "no robust spec keeps room on its inputs");
}

//! The warm step (docs/runtime.md, "The warm step") changes the work of a
//! step, not its answer. Every committed scenario's closed loop (the specs
//! and the goal fixtures) runs with the warm step and without it
//! (`Options::warm_step` off: the interior point on every subproblem):
//!
//! - at the firmware's settings, the statuses are the same step by step,
//!   and so are the violations and the goal step;
//! - with both solvers held to 10⁻¹¹ (residuals and gap) the costs agree
//!   to 10⁻⁶ relative. At the default 10⁻⁸ they agree as far on all but
//!   two loops, which amplify the interior point's own tolerance: there the
//!   warm step's plans match the tightly solved ones to 10⁻¹⁰ while the
//!   interior point's differ by 10⁻⁵ (docs/runtime.md says which and why).
//!
//! The refusal paths: with its cached factors spoiled before every step
//! (`WarmFault::StaleFactors`, the key kept) the convergence test must
//! refuse every warm step, so none is kept and the loop is the interior
//! point's, input for input; if the test were skipped the spoiled factors'
//! plans, which are not the optimum, would be kept. With its plans counted
//! as unverified (`WarmFault::Verification`) none is kept either. A guess
//! of the active set that is wrong (the shifted plan's, after the state is
//! pushed) is corrected by the rounds or refused, never kept unless it
//! passes the test.

mod common;

use common::root;
use mpcbf_runtime::{Controller, Model, Settings, Switches, WarmFault, workspace_len};
use mpcbf_sim::closed_loop::{Kind, Options, RunReport, Start, Trace, run, scenarios};

/// Relative tolerance on a run's cost with both solvers held tight.
const COST_TOL: f64 = 1e-6;

/// The solver held to 10⁻¹¹ (and allowed the iterations that takes).
fn tight() -> Settings {
    let mut s = Settings::default();
    s.solver.tol = 1e-11;
    s.solver.gap_tol = 1e-11;
    s.solver.max_iter = 80;
    s
}

/// The committed specs and goal fixtures.
fn committed() -> Vec<std::path::PathBuf> {
    let mut all = Vec::new();
    for dir in ["specs", "tests/goals"] {
        for e in std::fs::read_dir(root().join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "mpcbf") {
                all.push(p);
            }
        }
    }
    all.sort();
    all
}

/// Steps per scenario: the quadrotor is slow in the test profile, so every
/// scenario is capped at `MPCBF_WARM_STEPS` (default 150; `full` for none).
fn cap() -> Option<usize> {
    match std::env::var("MPCBF_WARM_STEPS").as_deref() {
        Ok("full") => None,
        Ok(v) => v.parse().ok(),
        Err(_) => Some(150),
    }
}

/// Every committed scenario, compiled, capped, labelled.
fn loops() -> Vec<(String, mpcbf_codegen::Compiled, Vec<Start>)> {
    committed()
        .into_iter()
        .map(|spec| {
            let c = mpcbf_codegen::compile_committed(&spec).unwrap();
            let name = spec.file_stem().unwrap().to_string_lossy().to_string();
            let mut starts = scenarios(&c.problem);
            for s in &mut starts {
                if let Some(n) = cap() {
                    s.steps = s.steps.min(n);
                }
            }
            (name, c, starts)
        })
        .collect()
}

fn same_statuses(label: &str, on: &(RunReport, Trace), off: &(RunReport, Trace)) {
    let ((r1, t1), (r2, t2)) = (on, off);
    assert_eq!(t1.statuses.len(), t2.statuses.len(), "{label}: steps");
    for (k, (a, b)) in t1.statuses.iter().zip(&t2.statuses).enumerate() {
        assert_eq!(
            std::mem::discriminant(a),
            std::mem::discriminant(b),
            "{label}: status at step {k}: {a:?} with the warm step, {b:?} without"
        );
    }
    assert_eq!(r1.violations, r2.violations, "{label}: violations");
    assert_eq!(r1.goal_reached_at, r2.goal_reached_at, "{label}: goal step");
}

fn kept(t: &Trace) -> usize {
    t.work.iter().map(|w| w.warm_steps).sum()
}

#[test]
fn every_committed_loop_keeps_its_statuses_with_the_warm_step() {
    let (mut hits, mut solves) = (0, 0);
    let doc = std::fs::read_to_string(root().join("docs/runtime.md")).unwrap();
    let mut stale = Vec::new();
    for (name, c, starts) in loops() {
        let (mut spec_hits, mut spec_solves) = (0, 0);
        for start in starts {
            let label = format!("{name}/{}", start.label);
            let on = run(&c, Kind::Mpcbf, &start, &Options::default());
            let off_opts = Options {
                warm_step: false,
                ..Options::default()
            };
            let off = run(&c, Kind::Mpcbf, &start, &off_opts);
            same_statuses(&label, &on, &off);
            assert_eq!(kept(&off.1), 0, "{label}: switched off, none is kept");
            let s: usize = on.1.work.iter().map(|w| w.subproblems).sum();
            println!(
                "{label}: {} of {s} subproblems by the warm step",
                kept(&on.1)
            );
            spec_hits += kept(&on.1);
            spec_solves += s;
        }
        // docs/runtime.md's hit rates are this test's, at the default cap.
        let token = format!("{name} {spec_hits}/{spec_solves}");
        if cap() == Some(150) && !doc.contains(&token) {
            stale.push(token);
        }
        hits += spec_hits;
        solves += spec_solves;
    }
    println!("all: {hits} of {solves} subproblems by the warm step");
    assert!(
        stale.is_empty(),
        "docs/runtime.md, \"The warm step\", should list {stale:?}"
    );
    assert!(
        hits * 5 > solves,
        "the warm step solved under a fifth of the subproblems"
    );
}

/// The relative difference of a loop's cost with and without the warm
/// step, both at `settings`.
fn cost_gap(c: &mpcbf_codegen::Compiled, start: &Start, settings: Settings, label: &str) -> f64 {
    let on_opts = Options {
        settings,
        ..Options::default()
    };
    let off_opts = Options {
        warm_step: false,
        ..on_opts.clone()
    };
    let on = run(c, Kind::Mpcbf, start, &on_opts);
    let off = run(c, Kind::Mpcbf, start, &off_opts);
    same_statuses(label, &on, &off);
    let (a, b) = (on.0.cost, off.0.cost);
    (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
}

#[test]
fn every_committed_loop_costs_the_same_with_the_warm_step() {
    let mut amplified = Vec::new();
    for (name, c, starts) in loops() {
        for start in starts {
            let label = format!("{name}/{}", start.label);
            let at_default = cost_gap(&c, &start, Settings::default(), &label);
            if at_default <= COST_TOL {
                continue;
            }
            // The loop amplifies the interior point's tolerance: held to
            // 10⁻¹¹, both must agree.
            let held = cost_gap(&c, &start, tight(), &label);
            assert!(
                held <= COST_TOL,
                "{label}: costs differ by {at_default:.2e} relative at the default \
                 tolerances and by {held:.2e} held tight"
            );
            amplified.push(label);
        }
    }
    println!("agreeing only when held tight: {amplified:?}");
    assert!(
        amplified.len() <= 3,
        "more loops than docs/runtime.md names disagree at the default tolerances: {amplified:?}"
    );
}

/// Runs 150 steps of linear2d's first scenario with `fault`, and beside
/// it without the warm step at the `reference` settings; returns the
/// largest input difference (over the steps whose warm step was kept, or
/// over all with a fault), the warm steps kept and the refusals counted.
fn with_fault(fault: Option<WarmFault>, reference: Settings) -> (f64, usize, [usize; 6]) {
    let steps = 150;
    let c = mpcbf_codegen::compile_committed(&root().join("specs/linear2d.mpcbf")).unwrap();
    let m = c.model();
    let d = m.dims();
    let sc = scenarios(&c.problem).remove(0);
    let (mut b1, mut b2) = (vec![0.0; workspace_len(d)], vec![0.0; workspace_len(d)]);
    let mut with = Controller::new(m.clone(), &mut b1, Settings::default()).unwrap();
    let mut without = Controller::new(m.clone(), &mut b2, reference).unwrap();
    without.set_switches(Switches {
        warm_step: false,
        ..Switches::FIRMWARE
    });
    with.inject_warm_fault(fault);
    let (mut x, mut next) = (sc.x0.clone(), vec![0.0; d.nx]);
    let (mut u1, mut u2) = (vec![0.0; d.nu], vec![0.0; d.nu]);
    let (mut worst, mut warm) = (0.0f64, 0);
    for k in 0..steps {
        let (s1, s2) = (with.step(&x, &mut u1), without.step(&x, &mut u2));
        assert_eq!(s1.is_certified(), s2.is_certified(), "step {k}");
        let kept = with.last_work().warm_steps;
        // Kept warm steps only, unless no warm step may be kept.
        if kept > 0 || fault.is_some() {
            for (a, b) in u1.iter().zip(&u2) {
                worst = worst.max((a - b).abs());
            }
        }
        warm += kept;
        // Both follow the loop without the warm step, so they see the same
        // states.
        m.step(&x, &u2, &mut next);
        std::mem::swap(&mut x, &mut next);
    }
    (worst, warm, with.warm_stats().refused)
}

#[test]
fn spoiled_factors_are_refused_by_the_convergence_test() {
    let (worst, warm, refusals) = with_fault(Some(WarmFault::StaleFactors), Settings::default());
    assert_eq!(warm, 0, "a warm step with spoiled factors was kept");
    // Refused as not optimal, or earlier as singular (spoiled gains can
    // make the Gram matrix indefinite); a step with nothing active has no
    // Gram matrix, and only the convergence test stands in its way.
    assert!(
        refusals[3] + refusals[4] > 50,
        "refusals {refusals:?}: too few"
    );
    // Every step was the interior point's, from the same warm starts.
    assert_eq!(worst, 0.0, "inputs differ without any warm step kept");
}

#[test]
fn unverified_warm_plans_fall_back_to_the_interior_point() {
    let (worst, warm, refusals) = with_fault(Some(WarmFault::Verification), Settings::default());
    assert_eq!(warm, 0);
    assert!(refusals[5] > 50, "refusals {refusals:?}");
    assert_eq!(worst, 0.0, "inputs differ without any warm step kept");
}

#[test]
fn without_a_fault_the_warm_step_is_kept_and_agrees() {
    // Against the interior point held to 10⁻¹¹: a kept warm step's plan is
    // the optimum, which the default interior point meets only to 10⁻⁵ on
    // this loop's flat directions (its own steps, not compared, differ
    // from the tight ones by as much, and the next plan's linearization
    // with them).
    let (worst, warm, _) = with_fault(None, tight());
    assert!(warm > 100, "only {warm} warm steps kept");
    assert!(worst < 1e-6, "kept warm steps' inputs differ by {worst}");
}

//! The work of a step: it never exceeds the worst case `mpcbf-gen budget`
//! prints, and dropping the previous input from the solver's state when the
//! cost has no rate term changes nothing but the work.

use mpcbf_codegen::lower::{lower, nonzeros};
use mpcbf_runtime::{BuildError, Controller, Model, Settings, budget_sparse, workspace_len};
use mpcbf_sim::Interpreted;
use mpcbf_tests::{generated, root};

fn problem(
    path: &str,
) -> (
    mpcbf_dsl::Problem,
    mpcbf_codegen::certify::certificate::Verified<mpcbf_codegen::certify::certificate::Certificate>,
) {
    let path = root().join(path);
    let p = mpcbf_codegen::load(&path).unwrap();
    let cert = mpcbf_codegen::certify::certificate::read(
        &mpcbf_codegen::certify::certificate::path_for(&path),
    )
    .unwrap();
    let v = mpcbf_codegen::certify::verify::verify(&p, cert).unwrap();
    (p, v)
}

/// Runs `steps` closed-loop steps of `m` (with the solver failing when
/// `fail`) and checks every step's work against the budget; returns the
/// most iterations a step took.
fn within_budget<M: Model + Clone>(name: &str, m: M, steps: usize, fail: bool) -> usize {
    let (p, _) = problem(&format!("specs/{name}.mpcbf"));
    let d = m.dims();
    let settings = Settings::default();
    let b = budget_sparse(d, &settings, nonzeros(&p));
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, settings).unwrap();
    c.inject_solver_failure(fail);
    let (mut x, mut u, mut next) = (p.scenarios[0].x0.clone(), vec![0.0; d.nu], vec![0.0; d.nx]);
    let mut most = 0;
    for k in 0..steps.min(p.scenarios[0].steps) {
        let status = c.step(&x, &mut u);
        let w = c.last_work();
        assert!(
            w.subproblems <= b.max_subproblems && w.iterations <= b.max_iterations,
            "{name} step {k} ({status:?}): {w:?} beyond the budget {b:?}"
        );
        // A step with a new plan solved at least one subproblem, in at
        // least one iteration or by the warm step.
        if matches!(status, mpcbf_runtime::Status::Optimal { .. }) {
            assert!(
                w.subproblems >= 1 && (w.iterations >= 1 || w.warm_steps >= 1),
                "{name} step {k}: {w:?}"
            );
        }
        assert!(w.warm_steps <= 1, "{name} step {k}: one warm step at most");
        most = most.max(w.iterations);
        m.step(&x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
    }
    most
}

#[test]
fn steps_stay_within_the_worst_case_budget() {
    let most = [
        within_budget("linear2d", generated::linear2d::Linear2d, 200, false),
        within_budget(
            "double_integrator",
            generated::double_integrator::DoubleIntegrator,
            200,
            false,
        ),
        within_budget(
            "superellipse",
            generated::superellipse::Superellipse,
            200,
            false,
        ),
        within_budget("van_der_pol", generated::van_der_pol::VanDerPol, 200, false),
        within_budget("quadrotor", generated::quadrotor::Quadrotor, 5, false),
    ];
    // Every loop solved something, so the bound was exercised.
    assert!(most.iter().all(|&m| m > 0), "{most:?}");
    // With the solver failing, steps solve nothing and count nothing.
    assert_eq!(
        within_budget("linear2d", generated::linear2d::Linear2d, 30, true),
        0
    );
}

/// A chain of double integrators has no rate term (S = 0), so its solver
/// state is x alone. Declaring a rate term anyway (ξ = (x, u_{k−1}) with a
/// zero block) must give the same closed loop: the same statuses, inputs
/// equal to 1e-9 relative over 100 steps, and the same iterations.
#[test]
fn the_state_without_a_rate_term_gives_the_same_closed_loop() {
    let (p, cert) = problem("tests/scaling/chain2_n10.mpcbf");
    let lean = lower(&p, &cert);
    assert!(!lean.dims.rate, "the chain has no rate weight");
    let mut augmented = lean.clone();
    augmented.dims.rate = true;
    let graph = mpcbf_codegen::route::build(&lean, p.mpc.goal_fixed_point.as_deref(), &[]);
    let models = [
        Interpreted::new(lean, Some(graph.clone())),
        Interpreted::new(augmented, Some(graph)),
    ];
    let d = models[0].dims();
    let mut bufs = [
        vec![0.0; workspace_len(models[0].dims())],
        vec![0.0; workspace_len(models[1].dims())],
    ];
    assert!(
        bufs[0].len() < bufs[1].len(),
        "the lean workspace is smaller"
    );
    let [b0, b1] = &mut bufs;
    let mut c0 = Controller::new(models[0].clone(), b0, Settings::default()).unwrap();
    let mut c1 = Controller::new(models[1].clone(), b1, Settings::default()).unwrap();
    let mut x = p.scenarios[0].x0.clone();
    let (mut u0, mut u1, mut next) = (vec![0.0; d.nu], vec![0.0; d.nu], vec![0.0; d.nx]);
    let mut optimal = 0;
    for k in 0..100 {
        let (s0, s1) = (c0.step(&x, &mut u0), c1.step(&x, &mut u1));
        assert_eq!(s0, s1, "step {k}");
        optimal += matches!(s0, mpcbf_runtime::Status::Optimal { .. }) as usize;
        for (a, b) in u0.iter().zip(&u1) {
            assert!(
                (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
                "step {k}: {u0:?} vs {u1:?}"
            );
        }
        models[0].step(&x, &u0, &mut next);
        std::mem::swap(&mut x, &mut next);
    }
    assert!(optimal > 50, "the loop solves ({optimal} optimal steps)");
}

/// A model that has a rate weight but says it has none is refused: its
/// solver state would have no room for the previous input.
#[test]
fn an_undeclared_rate_term_is_refused() {
    let (p, cert) = problem("specs/linear2d.mpcbf");
    let mut l = lower(&p, &cert);
    assert!(l.dims.rate);
    l.dims.rate = false;
    let m = Interpreted::new(l, None);
    let mut buf = vec![0.0; workspace_len(m.dims())];
    assert!(matches!(
        Controller::new(m, &mut buf, Settings::default()),
        Err(BuildError::UndeclaredRate)
    ));
}

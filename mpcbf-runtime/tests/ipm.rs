//! The interior point on problems with closed-form answers.

use mpcbf_runtime::ipm::{self, Dynamics, Problem, Settings, Shape, StageCost, Stages, Work};

/// `x⁺ = x + u`, one stage, cost `½u² + ½·w·x_1²`, and `count` copies of the
/// constraint `u ≥ floor` (as `floor − u ≤ 0`) at stage 0.
struct Scalar {
    w: f64,
    floor: f64,
    count: usize,
}

const ZERO: [f64; 1] = [0.0];

impl Stages for Scalar {
    fn shape(&self) -> Shape {
        Shape {
            nx: 1,
            nu: 1,
            n: 1,
            p: self.count,
            na: 1,
        }
    }
    fn cost(&self, k: usize) -> StageCost<'_> {
        // Stage 0: ½u²; stage 1: ½·w·x².
        let (q, r): (&[f64], &[f64]) = if k == 0 {
            (&ZERO, &[1.0])
        } else {
            (std::slice::from_ref(&self.w), &ZERO)
        };
        StageCost {
            q,
            m: &ZERO,
            r,
            qv: &ZERO,
            rv: &ZERO,
            constant: 0.0,
        }
    }
    fn count(&self, k: usize) -> usize {
        if k == 0 { self.count } else { 0 }
    }
    fn eval(
        &mut self,
        _: usize,
        _: &[f64],
        u: &[f64],
        c: &mut [f64],
        jac: &mut [f64],
        _refresh: bool,
    ) {
        for (i, ci) in c.iter_mut().enumerate() {
            *ci = self.floor - u[0];
            jac[2 * i] = 0.0;
            jac[2 * i + 1] = -1.0;
        }
    }
    fn add_hessian(&mut self, _: usize, _: &[f64], _: &[f64], _: &mut [f64]) {}
}

fn solve(prob: &mut Scalar, x0: f64) -> (ipm::Outcome, f64) {
    let s = prob.shape();
    let mut buf = vec![0.0; ipm::work_len(s)];
    let mut work = Work::new(&mut buf, s).unwrap();
    let mut u = [0.0];
    let problem = Problem {
        dynamics: Dynamics {
            a: &[1.0],
            b: &[1.0],
            c: &[0.0],
            varying: false,
        },
        stages: prob,
        x0: &[x0],
        lo: &[-10.0],
        hi: &[10.0],
    };
    let out = ipm::solve(problem, &mut work, &mut u, &Settings::default(), None);
    (out, u[0])
}

#[test]
fn an_unconstrained_quadratic_reaches_its_closed_form_optimum() {
    // ½u² + ½w(x0 + u)² is least at u = −w·x0/(1 + w), with value
    // ½·w·x0²/(1 + w). Tolerance 1e-6 (the solver stops at 1e-8 residuals
    // and a 1e-7 relative gap).
    for (w, x0) in [(1.0, 1.0), (4.0, -0.5), (0.25, 3.0)] {
        let (out, u) = solve(
            &mut Scalar {
                w,
                floor: 0.0,
                count: 0,
            },
            x0,
        );
        assert!(out.converged, "{out:?}");
        let u_star = -w * x0 / (1.0 + w);
        assert!(
            (u - u_star).abs() <= 1e-6,
            "w {w}, x0 {x0}: u {u} vs {u_star}"
        );
        let f_star = 0.5 * w * x0 * x0 / (1.0 + w);
        assert!((out.objective - f_star).abs() <= 1e-6 * (1.0 + f_star));
    }
}

#[test]
fn an_active_constraint_holds_the_input_at_its_floor() {
    // With w = 1, x0 = 1 the free optimum is u = −0.5; `u ≥ −0.2` binds.
    let (out, u) = solve(
        &mut Scalar {
            w: 1.0,
            floor: -0.2,
            count: 2,
        },
        1.0,
    );
    assert!(out.converged, "{out:?}");
    assert!((u + 0.2).abs() <= 1e-6, "u = {u}");
    assert!(u >= -0.2 - 1e-8, "feasible to the residual tolerance");
}

#[test]
fn an_infeasible_problem_does_not_converge() {
    // `u ≥ 20` against the bound `u ≤ 10`.
    let (out, _) = solve(
        &mut Scalar {
            w: 1.0,
            floor: 20.0,
            count: 1,
        },
        1.0,
    );
    assert!(!out.converged, "{out:?}");
}

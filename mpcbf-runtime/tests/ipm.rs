//! The interior point on problems with closed-form answers.

use mpcbf_runtime::ipm::{
    self, Dynamics, Generic, Problem, Settings, Shape, StageCost, Stages, Work,
};

/// `x⁺ = x + u`, one stage, cost `½u² + ½·w·x_1²`, and `count` copies of the
/// constraint `u ≥ floor` (as `floor − u ≤ 0`) at stage 0.
struct Scalar {
    w: f64,
    floor: f64,
    count: usize,
}

const ZERO: [f64; 1] = [0.0];

impl Stages for Scalar {
    type Kernels = Generic;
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
        assert!(out.converged(), "{out:?}");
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
    assert!(out.converged(), "{out:?}");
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
    assert!(out.termination.no_feasible_point(), "{out:?}");
}

/// `k` double integrators (`nx = 2k`, `nu = k`, dt = 0.1) over `n` stages,
/// cost `½‖x_k − goal‖² + ½·0.1‖u_k‖²` at every stage, one general
/// constraint per stage from stage 1 on (`x_k[1] ≤ 0.4`: a state bound),
/// and the input box `±1`.
struct Chain {
    nx: usize,
    nu: usize,
    n: usize,
    q: Vec<f64>,
    r: Vec<f64>,
    m: Vec<f64>,
    qv: Vec<f64>,
    rv: Vec<f64>,
}

impl Chain {
    fn new(k: usize, n: usize) -> Self {
        let (nx, nu) = (2 * k, k);
        let mut q = vec![0.0; nx * nx];
        let mut r = vec![0.0; nu * nu];
        for i in 0..nx {
            q[i * nx + i] = 1.0;
        }
        for i in 0..nu {
            r[i * nu + i] = 0.1;
        }
        // The goal is 1 in every position: qv = −Q·goal.
        let qv = (0..nx)
            .map(|i| if i % 2 == 0 { -1.0 } else { 0.0 })
            .collect();
        Chain {
            nx,
            nu,
            n,
            q,
            r,
            m: vec![0.0; nx * nu],
            qv,
            rv: vec![0.0; nu],
        }
    }

    fn matrices(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let (nx, nu, dt) = (self.nx, self.nu, 0.1);
        let (mut a, mut b) = (vec![0.0; nx * nx], vec![0.0; nx * nu]);
        for j in 0..nu {
            let (p, v) = (2 * j, 2 * j + 1);
            a[p * nx + p] = 1.0;
            a[p * nx + v] = dt;
            a[v * nx + v] = 1.0;
            b[p * nu + j] = 0.5 * dt * dt;
            b[v * nu + j] = dt;
        }
        (a, b, vec![0.0; nx])
    }
}

impl Stages for Chain {
    type Kernels = Generic;
    fn shape(&self) -> Shape {
        Shape {
            nx: self.nx,
            nu: self.nu,
            n: self.n,
            p: self.n,
            na: self.nx,
        }
    }
    fn cost(&self, _: usize) -> StageCost<'_> {
        StageCost {
            q: &self.q,
            m: &self.m,
            r: &self.r,
            qv: &self.qv,
            rv: &self.rv,
            constant: 0.0,
        }
    }
    fn count(&self, k: usize) -> usize {
        usize::from(k >= 1)
    }
    fn eval(&mut self, _: usize, x: &[f64], _: &[f64], c: &mut [f64], jac: &mut [f64], _: bool) {
        if let Some(c) = c.first_mut() {
            *c = x[1] - 0.4;
            jac.fill(0.0);
            jac[1] = 1.0;
        }
    }
    fn add_hessian(&mut self, _: usize, _: &[f64], _: &[f64], _: &mut [f64]) {}
}

/// Solves `chain` from `x0` with its matrices given once (time-invariant)
/// or once per stage (varying); the inputs and the outcome.
fn solve_chain(chain: &mut Chain, x0: &[f64], varying: bool) -> (ipm::Outcome, Vec<f64>) {
    let u0 = vec![0.0; chain.n * chain.nu];
    let (out, u, _) = solve_chain_from(chain, x0, varying, &u0, &Settings::default(), None);
    (out, u)
}

#[test]
fn sparse_products_give_the_dense_results_to_the_bit() {
    // Time-invariant dynamics run their products over the masks of A and B
    // (the Riccati products from 6 states on, the rollouts and the adjoint
    // recursion from 8); per-stage dynamics build a pattern per stage for
    // the Riccati products and keep every other product dense. Both must
    // add the same terms in the same order: equal bits, tolerance 0.
    for k in [1, 2, 3, 4, 5] {
        let x0: Vec<f64> = (0..2 * k).map(|i| 0.1 * i as f64 - 0.3).collect();
        let (fixed, u_fixed) = solve_chain(&mut Chain::new(k, 8), &x0, false);
        let (varying, u_varying) = solve_chain(&mut Chain::new(k, 8), &x0, true);
        assert!(fixed.converged(), "k = {k}: {fixed:?}");
        assert_eq!(fixed.iterations, varying.iterations, "k = {k}");
        assert_eq!(fixed.objective.to_bits(), varying.objective.to_bits());
        let bits = |u: &[f64]| u.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&u_fixed), bits(&u_varying), "k = {k}");
        // The bounds bind (the goal is far for a ±1 input), so the box's
        // duals take part too.
        assert!(u_fixed.iter().any(|v| (v.abs() - 1.0).abs() < 1e-6));
    }
}

/// Solves `chain` from `x0` (its matrices given once, or once per stage
/// when `varying`), starting the inputs at `u0` and the slacks and duals at
/// `start` if given: the outcome, the inputs and the slacks and duals it
/// ended with (`s`, `z`, `zb`).
fn solve_chain_from(
    chain: &mut Chain,
    x0: &[f64],
    varying: bool,
    u0: &[f64],
    settings: &Settings,
    start: Option<&[Vec<f64>; 3]>,
) -> (ipm::Outcome, Vec<f64>, [Vec<f64>; 3]) {
    let s = chain.shape();
    let (a, b, c) = chain.matrices();
    let times = if varying { s.n } else { 1 };
    let (a, b, c) = (a.repeat(times), b.repeat(times), c.repeat(times));
    let mut buf = vec![0.0; ipm::work_len(s)];
    let mut work = Work::new(&mut buf, s).unwrap();
    let nv = s.n * s.nu;
    let mut u = u0.to_vec();
    let (lo, hi) = (vec![-1.0; nv], vec![1.0; nv]);
    let problem = Problem {
        dynamics: Dynamics {
            a: &a,
            b: &b,
            c: &c,
            varying,
        },
        stages: chain,
        x0,
        lo: &lo,
        hi: &hi,
    };
    let start = start.map(|[s, z, zb]| ipm::Duals { s, z, zb });
    let out = ipm::solve(problem, &mut work, &mut u, settings, start);
    let d = work.duals();
    let duals = [d.s.to_vec(), d.z.to_vec(), d.zb.to_vec()];
    (out, u, duals)
}

#[test]
fn split_steps_reach_the_same_optimum_from_a_cold_start_on_the_bounds() {
    // The goal is +1 in every position and the inputs start on their lower
    // bound (as a saturated local law leaves them), so the first Newton
    // step moves every input away from it, which is where separate primal
    // and dual steps differ from one step for both. Both rules must reach
    // the same optimum (strictly convex, so unique; tolerances 1e-6 on the
    // objective, relative, and 1e-5 on the inputs, from the solver's 1e-8
    // residuals and 1e-7 gap), and the split one in no more iterations.
    // What it saves on real subproblems is measured on the specs
    // (mpcbf-sim/tests/runtime.rs).
    for k in [1, 2, 4] {
        let n = 10;
        let x0 = vec![0.0; 2 * k];
        let u0 = vec![-1.0; n * k];
        let split = Settings::default();
        assert!(split.split_cold, "split steps are the default");
        let joint = Settings {
            split_cold: false,
            ..Settings::default()
        };
        let (a, ua, _) = solve_chain_from(&mut Chain::new(k, n), &x0, false, &u0, &split, None);
        let (b, ub, _) = solve_chain_from(&mut Chain::new(k, n), &x0, false, &u0, &joint, None);
        assert!(a.converged() && b.converged(), "k = {k}: {a:?} {b:?}");
        assert!(
            (a.objective - b.objective).abs() <= 1e-6 * (1.0 + b.objective.abs()),
            "k = {k}: {} vs {}",
            a.objective,
            b.objective
        );
        for (x, y) in ua.iter().zip(&ub) {
            assert!((x - y).abs() <= 1e-5, "k = {k}: {ua:?} vs {ub:?}");
        }
        assert!(
            a.iterations <= b.iterations,
            "k = {k}: split steps took {} iterations, one step {}",
            a.iterations,
            b.iterations
        );
    }
}

#[test]
fn a_warm_start_takes_one_step_for_primal_and_dual_either_way() {
    // `split_cold` is about cold starts only: a solve from the slacks and
    // duals of an earlier one is the same to the bit with it on or off.
    let (k, n) = (2, 10);
    let x0 = vec![0.0; 2 * k];
    let settings = Settings::default();
    let (first, u, duals) = solve_chain_from(
        &mut Chain::new(k, n),
        &x0,
        false,
        &vec![-1.0; n * k],
        &settings,
        None,
    );
    assert!(first.converged(), "{first:?}");
    // The next state, as a closed loop would meet it, from the same start.
    let x1 = vec![0.05; 2 * k];
    let joint = Settings {
        split_cold: false,
        ..settings
    };
    let (a, ua, _) = solve_chain_from(
        &mut Chain::new(k, n),
        &x1,
        false,
        &u,
        &settings,
        Some(&duals),
    );
    let (b, ub, _) = solve_chain_from(&mut Chain::new(k, n), &x1, false, &u, &joint, Some(&duals));
    assert!(a.converged(), "{a:?}");
    assert_eq!(a.iterations, b.iterations);
    assert_eq!(a.objective.to_bits(), b.objective.to_bits());
    let bits = |u: &[f64]| u.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&ua), bits(&ub));
}

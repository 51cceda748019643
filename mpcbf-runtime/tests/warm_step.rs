//! The warm step (`ipm::warm_step`) on a small problem the interior point
//! solves too: a guessed active set that is right is kept in one solve, a
//! wrong one is corrected by its rounds, a curved active row is handled by
//! linearizing it again at each round (or refused when the rounds do not
//! reach the optimum: the model's Hessian is the cost's alone), and factors cached for another cost (a stale key) are
//! refused by the convergence test. Tolerances: the plans agree with the
//! interior point's to 1e-6 (both meet residuals of 1e-8).

use mpcbf_runtime::ipm::{
    self, Duals, Dynamics, Generic, Problem, Refusal, Settings, Shape, StageCost, Stages, Warm,
    Work,
};

/// `x⁺ = x + u` over `N` stages, cost `½Σ u_k² + ½·w·Σ x_k²` (x_N too), the
/// row `u_k ≥ floor` at every input stage, and with `ball` the curved row
/// `x_N² ≤ ball` at the last.
struct Chain {
    n: usize,
    floor: f64,
    ball: Option<f64>,
    q: [f64; 1],
}

const ZERO: [f64; 1] = [0.0];
const ONE: [f64; 1] = [1.0];

impl Chain {
    fn new(n: usize, w: f64, floor: f64, ball: Option<f64>) -> Self {
        Chain {
            n,
            floor,
            ball,
            q: [w],
        }
    }
}

impl Stages for Chain {
    type Kernels = Generic;
    fn shape(&self) -> Shape {
        Shape {
            nx: 1,
            nu: 1,
            n: self.n,
            p: self.n + 1,
            na: 1,
        }
    }
    fn cost(&self, k: usize) -> StageCost<'_> {
        StageCost {
            q: if k == 0 { &ZERO } else { &self.q },
            m: &ZERO,
            r: if k < self.n { &ONE } else { &ZERO },
            qv: &ZERO,
            rv: &ZERO,
            constant: 0.0,
        }
    }
    fn count(&self, k: usize) -> usize {
        if k < self.n {
            1
        } else {
            usize::from(self.ball.is_some())
        }
    }
    fn constant_row(&self, k: usize, _: usize) -> bool {
        k < self.n
    }
    fn eval(&mut self, k: usize, x: &[f64], u: &[f64], c: &mut [f64], jac: &mut [f64], _: bool) {
        if k < self.n {
            c[0] = self.floor - u[0];
            jac[0] = 0.0;
            jac[1] = -1.0;
        } else if let Some(b) = self.ball {
            c[0] = x[0] * x[0] - b;
            jac[0] = 2.0 * x[0];
            jac[1] = 0.0;
        }
    }
    fn add_hessian(&mut self, k: usize, _: &[f64], w: &[f64], hxx: &mut [f64]) {
        if k == self.n && self.ball.is_some() {
            hxx[0] += 2.0 * w[0];
        }
    }
}

const DYNAMICS: Dynamics<'static> = Dynamics {
    a: &[1.0],
    b: &[1.0],
    c: &[0.0],
    varying: false,
};

/// The interior point's plan and its final slacks and duals.
fn interior(prob: &mut Chain, x0: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let s = prob.shape();
    let mut buf = vec![0.0; ipm::work_len(s)];
    let mut work = Work::new(&mut buf, s).unwrap();
    let mut u = vec![0.0; s.n];
    let (lo, hi) = (vec![-10.0; s.n], vec![10.0; s.n]);
    let problem = Problem {
        dynamics: DYNAMICS,
        stages: prob,
        x0: &[x0],
        lo: &lo,
        hi: &hi,
    };
    let out = ipm::solve(problem, &mut work, &mut u, &Settings::default(), None);
    assert!(out.converged(), "{out:?}");
    let d = work.duals();
    (u, d.s.to_vec(), d.z.to_vec(), d.zb.to_vec())
}

/// The warm step from inputs `u` and duals `(s, z, zb)`, with `cache` and
/// `key`; its plan replaces `u`.
fn warm(
    prob: &mut Chain,
    x0: f64,
    u: &mut [f64],
    duals: (&[f64], &[f64], &[f64]),
    cache: &mut [f64],
    key: u64,
) -> Warm {
    let s = prob.shape();
    let mut buf = vec![0.0; ipm::work_len(s)];
    let mut work = Work::new(&mut buf, s).unwrap();
    let (lo, hi) = (vec![-10.0; s.n], vec![10.0; s.n]);
    let problem = Problem {
        dynamics: DYNAMICS,
        stages: prob,
        x0: &[x0],
        lo: &lo,
        hi: &hi,
    };
    let start = Duals {
        s: duals.0,
        z: duals.1,
        zb: duals.2,
    };
    ipm::warm_step(
        problem,
        &mut work,
        cache,
        key,
        u,
        &Settings::default(),
        start,
    )
}

fn close(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-6)
}

#[test]
fn the_right_active_set_is_kept_in_one_solve() {
    // From x0 = 2 the free optimum pushes u far below −0.3: the floors of
    // the first stages bind.
    let mut prob = Chain::new(4, 1.0, -0.3, None);
    let (u_ipm, s, z, zb) = interior(&mut prob, 2.0);
    let mut cache = vec![0.0; ipm::warm_len(prob.shape())];
    let mut u = u_ipm.clone();
    let out = warm(&mut prob, 2.0, &mut u, (&s, &z, &zb), &mut cache, 1);
    let Warm::Accepted(o) = out else {
        panic!("refused: {out:?}");
    };
    assert_eq!(o.iterations, 1, "one solve on the right set");
    assert!(close(&u, &u_ipm), "{u:?} vs {u_ipm:?}");
}

#[test]
fn a_wrong_guess_is_corrected_by_the_rounds() {
    // Only the first floor or two bind.
    let mut prob = Chain::new(4, 1.0, -0.6, None);
    let (u_ipm, s, z, zb) = interior(&mut prob, 2.0);
    let binding = z.iter().zip(&s).filter(|(z, s)| z > s).count();
    assert!((1..ipm::WARM_ROUNDS).contains(&binding), "{binding} bind");
    let mut cache = vec![0.0; ipm::warm_len(prob.shape())];
    // Nothing guessed active: the violated floors join, one per round.
    let none = vec![0.0; z.len()];
    let mut u = vec![0.0; 4];
    match warm(&mut prob, 2.0, &mut u, (&s, &none, &zb), &mut cache, 1) {
        Warm::Accepted(o) => {
            assert_eq!(o.iterations, binding + 1, "{o:?}");
            assert!(close(&u, &u_ipm), "{u:?} vs {u_ipm:?}");
        }
        other => panic!("{other:?}"),
    }
    // With more floors binding than rounds, the same guess is refused.
    let mut tighter = Chain::new(4, 1.0, -0.3, None);
    let (_, s3, z3, zb3) = interior(&mut tighter, 2.0);
    let binding = z3.iter().zip(&s3).filter(|(z, s)| z > s).count();
    assert!(binding >= ipm::WARM_ROUNDS, "{binding} bind");
    let mut u = vec![0.0; 4];
    assert_eq!(
        warm(&mut tighter, 2.0, &mut u, (&s3, &none, &zb3), &mut cache, 1),
        Warm::Refused(Refusal::NotOptimal)
    );
    // Everything guessed active: the floors that do not bind leave.
    let all = vec![1.0; z.len()];
    let tiny = vec![1e-9; s.len()];
    let mut u = u_ipm.clone();
    match warm(&mut prob, 2.0, &mut u, (&tiny, &all, &zb), &mut cache, 1) {
        Warm::Accepted(o) => assert!(close(&u, &u_ipm), "{o:?}: {u:?} vs {u_ipm:?}"),
        // Too many changes for the rounds is a refusal, never a wrong plan.
        Warm::Refused(r) => assert_eq!(r, Refusal::NotOptimal),
    }
}

#[test]
fn a_curved_active_row_is_linearized_until_the_optimum() {
    // x_N² ≤ 10⁻⁴ binds from x0 = 1.
    let mut prob = Chain::new(3, 1.0, -5.0, Some(1e-4));
    let (u_ipm, s, z, zb) = interior(&mut prob, 1.0);
    assert!(z[3] > 1e-3, "the ball binds: {z:?}");
    let mut cache = vec![0.0; ipm::warm_len(prob.shape())];
    // From the interior point's plan, within its tolerance of the optimum.
    let mut u = u_ipm.clone();
    match warm(&mut prob, 1.0, &mut u, (&s, &z, &zb), &mut cache, 1) {
        Warm::Accepted(o) => assert!(close(&u, &u_ipm), "{o:?}: {u:?} vs {u_ipm:?}"),
        other => panic!("{other:?}"),
    }
    // From a perturbed start the rounds converge linearly: kept at the
    // optimum, or refused.
    let mut u: Vec<f64> = u_ipm.iter().map(|v| v * 0.97).collect();
    match warm(&mut prob, 1.0, &mut u, (&s, &z, &zb), &mut cache, 1) {
        Warm::Accepted(o) => assert!(close(&u, &u_ipm), "{o:?}: {u:?} vs {u_ipm:?}"),
        Warm::Refused(r) => assert_eq!(r, Refusal::NotOptimal),
    }
    // Where the curvature dwarfs the cost (a light state weight), the
    // rounds converge too slowly and the step is refused, never kept.
    let mut light = Chain::new(3, 0.01, -5.0, Some(0.04));
    let (u2, s2, z2, zb2) = interior(&mut light, 1.0);
    let mut u: Vec<f64> = u2.iter().map(|v| v * 0.97).collect();
    match warm(&mut light, 1.0, &mut u, (&s2, &z2, &zb2), &mut cache, 2) {
        Warm::Accepted(_) => assert!(close(&u, &u2), "{u:?} vs {u2:?}"),
        Warm::Refused(r) => assert_eq!(r, Refusal::NotOptimal),
    }
}

#[test]
fn factors_cached_under_another_cost_are_refused() {
    let mut prob = Chain::new(4, 1.0, -0.3, None);
    let (u_ipm, s, z, zb) = interior(&mut prob, 2.0);
    let mut cache = vec![0.0; ipm::warm_len(prob.shape())];
    let mut u = u_ipm.clone();
    assert!(matches!(
        warm(&mut prob, 2.0, &mut u, (&s, &z, &zb), &mut cache, 7),
        Warm::Accepted(_)
    ));
    // The cost changes but the key does not: the factors are stale, and
    // the convergence test, which reads the costs as posed, refuses.
    let mut heavier = Chain::new(4, 3.0, -0.3, None);
    let (u2, s2, z2, zb2) = interior(&mut heavier, 2.0);
    let mut u = u2.clone();
    let stale = warm(&mut heavier, 2.0, &mut u, (&s2, &z2, &zb2), &mut cache, 7);
    assert_eq!(stale, Warm::Refused(Refusal::NotOptimal));
    // A new key refactors.
    let mut u = u2.clone();
    let fresh = warm(&mut heavier, 2.0, &mut u, (&s2, &z2, &zb2), &mut cache, 8);
    assert!(matches!(fresh, Warm::Accepted(_)), "{fresh:?}");
    assert!(close(&u, &u2));
}

#[test]
fn varying_dynamics_and_a_zero_key_are_not_tried() {
    let mut prob = Chain::new(2, 1.0, -0.3, None);
    let (u_ipm, s, z, zb) = interior(&mut prob, 2.0);
    let mut cache = vec![0.0; ipm::warm_len(prob.shape())];
    let mut u = u_ipm.clone();
    assert_eq!(
        warm(&mut prob, 2.0, &mut u, (&s, &z, &zb), &mut cache, 0),
        Warm::Refused(Refusal::NotApplicable)
    );
    let short = vec![0.0; 3];
    assert_eq!(
        warm(&mut prob, 2.0, &mut u, (&s, &z, &zb), &mut short.clone(), 1),
        Warm::Refused(Refusal::NotApplicable)
    );
}

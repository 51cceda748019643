//! The tube of polynomial dynamics (docs/robust.md, "Polynomial
//! dynamics"): the error boxes of a nonlinear map under a Lipschitz bound,
//! which `crate::certify::tube` turns into its tables. The linear tube
//! propagates errors through `Φ^k`; a nonlinear map has no such power, so
//! its error is bounded stage by stage, after Limon, Alamo & Camacho
//! (CDC 2002):
//!
//! ```text
//! e_{k+1} = f_d(z + e, v + K_t e) − f_d(z, v) + w,   |e_{k+1}| ≤ M |e_k| + m
//! ```
//!
//! with `M ≥ |∂f_d/∂x + g_d K_t|` entrywise over a box `X ⊇` safe set and
//! the input box `U`, by the mean-value theorem along the segment. The
//! boxes `ē_0 = 0, ē_{k+1} = ē_k + d̄_k, d̄_0 = m, d̄_{k+1} = M d̄_k` then
//! have the linear tube's additive structure, so its tightened checks and
//! the argument of Theorems 1 and 2 carry over.
//!
//! Every bound is an interval evaluation with outward rounding
//! (`crate::certify::interval::Interval`): it holds for the exact polynomials.

use mpcbf_dsl::Problem;
use mpcbf_dsl::problem::ControlAffine;
use nalgebra::DMatrix;

use crate::certify::interval::{self, Interval, up};
use crate::certify::linalg::lqr;
use crate::certify::polynomial_loop;
use crate::certify::sampling_gap::{self, Field};

/// Sub-boxes per state of the Jacobian bound over the safe box (as many
/// as the sampling bound uses).
fn cuts(n: usize) -> usize {
    sampling_gap::default_cuts(n)
}

/// `M ≥ |∂f_d/∂x(x, u) + g_d(x) K|` entrywise for every `x` in the box
/// `states` and `u` in `inputs`: the largest magnitude of the interval
/// evaluation over the box's sub-boxes.
pub fn jacobian_bound(
    map: &ControlAffine,
    gain: &DMatrix<f64>,
    states: &[(f64, f64)],
    inputs: &[Interval],
) -> DMatrix<f64> {
    let n = states.len();
    let field = Field::of(map, n);
    let mut m = DMatrix::zeros(n, n);
    for sub in interval::sub_boxes(states, cuts(n)) {
        for i in 0..n {
            for k in 0..n {
                let v = field.closed(gain, i, k, &sub, inputs);
                m[(i, k)] = f64::max(m[(i, k)], v.mag());
            }
        }
    }
    m
}

/// `M v`, each product and sum rounded up (`M, v ≥ 0`).
pub(crate) fn mul_up(m: &DMatrix<f64>, v: &[f64]) -> Vec<f64> {
    (0..m.nrows())
        .map(|i| {
            v.iter()
                .enumerate()
                .fold(0.0, |acc, (l, x)| up(acc + up(m[(i, l)] * x)))
        })
        .collect()
}

/// `|K| v` per row of `rows` (`rows · K`, entrywise magnitude), rounded up,
/// with the rounding of the product `rows · K` itself.
fn correction(rows: &DMatrix<f64>, gain: &DMatrix<f64>, e: &[f64]) -> Vec<f64> {
    mul_up(&crate::certify::tube::linear::product_bound(rows, gain), e)
}

/// The error boxes of polynomial dynamics, for `crate::certify::tube` to turn into
/// a `Tube`.
pub struct Tables {
    /// `K_t`.
    pub gain: DMatrix<f64>,
    /// `M ≥ |∂f_d/∂x + g_d K_t|` entrywise over the safe box and the input
    /// box.
    pub bound: DMatrix<f64>,
    /// `ē_k`, `k = 0 … N`.
    pub state: Vec<Vec<f64>>,
    /// `T_k = |K_t| ē_k` per input, `k = 0 … N − 1`.
    pub inputs: Vec<Vec<f64>>,
    /// `T_k = |a K_t| ē_k` per polytopic input row.
    pub rows: Vec<Vec<f64>>,
    /// `d̄_{N−1} = M^{N−1} m`: how far a first-stage disturbance has moved
    /// the last stage of a shifted plan.
    pub terminal: Vec<f64>,
}

/// The error boxes of polynomial dynamics with half-widths `m`: the tube
/// gain is zero or the LQR gain of the linearization at the goal,
/// whichever leaves the smaller last box. `None` when the safe set bounds
/// no box.
pub fn tables(problem: &Problem, map: &ControlAffine, m: &[f64]) -> Option<Tables> {
    let (n, nu) = (problem.n(), problem.m());
    let states = interval::safe_box(&problem.safe_set, n)?;
    let inputs = interval::input_box(problem);
    let (a, b) = polynomial_loop::linearization(map, &problem.mpc.goal, &problem.mpc.goal_input);
    let mut gains = vec![DMatrix::zeros(nu, n)];
    if let Some(k) = lqr(
        &a,
        &b,
        &problem.mpc.weights.state,
        &problem.mpc.weights.input,
    ) {
        gains.push(k);
    }
    let size = |t: &Tables| t.state[t.state.len() - 1].iter().sum::<f64>();
    gains
        .into_iter()
        .map(|gain| {
            let bound = jacobian_bound(map, &gain, &states, &inputs);
            boxes(problem, m, gain, bound)
        })
        .reduce(|best, t| if size(&t) < size(&best) { t } else { best })
}

/// The boxes of a tube with gain `K_t` and Jacobian bound `M`.
fn boxes(problem: &Problem, m: &[f64], gain: DMatrix<f64>, bound: DMatrix<f64>) -> Tables {
    let (n, nu, horizon) = (problem.n(), problem.m(), problem.mpc.horizon);
    let identity = DMatrix::identity(nu, nu);
    let rows = DMatrix::from_fn(problem.input_rows.len(), nu, |r, j| {
        problem.input_rows[r].coeffs[j]
    });
    let mut state = vec![vec![0.0; n]];
    let mut growth = m.to_vec();
    let mut terminal = growth.clone();
    for k in 0..horizon {
        if k + 1 == horizon {
            terminal = growth.clone();
        }
        let next: Vec<f64> = state[k]
            .iter()
            .zip(&growth)
            .map(|(e, d)| up(e + d))
            .collect();
        state.push(next);
        growth = mul_up(&bound, &growth);
    }
    let inputs = (0..horizon)
        .map(|k| correction(&identity, &gain, &state[k]))
        .collect();
    let rows = (0..horizon)
        .map(|k| correction(&rows, &gain, &state[k]))
        .collect();
    Tables {
        gain,
        bound,
        state,
        inputs,
        rows,
        terminal,
    }
}

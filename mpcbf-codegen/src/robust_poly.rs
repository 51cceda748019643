//! Robustness for polynomial dynamics (docs/robust.md, "Polynomial
//! dynamics"): the tube of a nonlinear map under a Lipschitz bound, and the
//! robust conditions of a polynomial set. The linear tube (`crate::tube`)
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
//! (`crate::sampling::Interval`): it holds for the exact polynomials.

use mpcbf_dsl::Problem;
use mpcbf_dsl::model::ControlAffine;
use nalgebra::{DMatrix, DVector};

use crate::certificate::CertifiedSet;
use crate::closed_loop;
use crate::sampling::{self, Field, Interval, up};
use crate::tube::{self, Tube, TubeError};

/// Sub-boxes per state of the Jacobian bound over the safe box (as many
/// as the sampling bound uses).
fn cuts(n: usize) -> usize {
    sampling::default_cuts(n)
}

/// Sub-boxes per state of the closed loop's Lipschitz bound over a set's
/// bounding box.
const SET_CUTS: usize = 4;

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
    for sub in sampling::sub_boxes(states, cuts(n)) {
        for i in 0..n {
            for k in 0..n {
                let v = closed_entry(&field, gain, i, k, &sub, inputs);
                m[(i, k)] = f64::max(m[(i, k)], v.mag());
            }
        }
    }
    m
}

/// `∂f_i/∂x_k + Σ_l g_il K_lk` over a box of states and inputs.
fn closed_entry(
    field: &Field,
    gain: &DMatrix<f64>,
    i: usize,
    k: usize,
    x: &[Interval],
    u: &[Interval],
) -> Interval {
    let mut v = field.df(i, k, x, u);
    for l in 0..gain.nrows() {
        v = v.add(field.g(i, l, x).mul(Interval::point(gain[(l, k)])));
    }
    v
}

/// The input box as intervals.
fn input_box(problem: &Problem) -> Vec<Interval> {
    problem
        .u_lower()
        .iter()
        .zip(problem.u_upper())
        .map(|(&l, h)| Interval::new(l, h))
        .collect()
}

/// `M v`, each product and sum rounded up (`M, v ≥ 0`).
fn mul_up(m: &DMatrix<f64>, v: &[f64]) -> Vec<f64> {
    (0..m.nrows())
        .map(|i| {
            v.iter()
                .enumerate()
                .fold(0.0, |acc, (l, x)| up(acc + up(m[(i, l)] * x)))
        })
        .collect()
}

/// `|K| v` per row of `rows` (`rows · K`, entrywise magnitude), rounded up.
fn correction(rows: &DMatrix<f64>, gain: &DMatrix<f64>, e: &[f64]) -> Vec<f64> {
    mul_up(&(rows * gain).abs(), e)
}

/// The tube of polynomial dynamics with half-widths `m`: the tube gain is
/// zero or the LQR gain of the linearization at the goal, whichever leaves
/// the smaller last box.
pub fn tube(problem: &Problem, map: &ControlAffine, m: Vec<f64>) -> Result<Tube, TubeError> {
    let (n, nu) = (problem.n(), problem.m());
    let states = sampling::safe_box(&problem.safe_set, n).ok_or(TubeError::Unbounded)?;
    let inputs = input_box(problem);
    let (a, b) = closed_loop::linearization(map, &problem.mpc.goal, &problem.mpc.goal_input);
    let mut gains = vec![DMatrix::zeros(nu, n)];
    if let Some(k) = tube::lqr(&a, &b, &problem.mpc.weights.state, &problem.mpc.weights.input) {
        gains.push(k);
    }
    let mut best: Option<Tube> = None;
    for gain in gains {
        let bound = jacobian_bound(map, &gain, &states, &inputs);
        let t = tables(problem, &m, gain, bound)?;
        let size = |t: &Tube| t.state[t.horizon()].iter().sum::<f64>();
        if best.as_ref().is_none_or(|b| size(&t) < size(b)) {
            best = Some(t);
        }
    }
    best.ok_or(TubeError::NoGain)
}

/// The tables of a tube with gain `K_t` and Jacobian bound `M` (stored in
/// `phi`).
fn tables(
    problem: &Problem,
    m: &[f64],
    gain: DMatrix<f64>,
    bound: DMatrix<f64>,
) -> Result<Tube, TubeError> {
    let (n, nu, horizon) = (problem.n(), problem.m(), problem.mpc.horizon);
    let identity = DMatrix::identity(nu, nu);
    let rows = DMatrix::from_fn(problem.input_rows.len(), nu, |r, j| {
        problem.input_rows[r].coeffs[j]
    });
    let mut state = vec![vec![0.0; n]];
    let mut growth = m.to_vec();
    // `d̄_{N−1}`: how far a disturbance at the first stage has moved the
    // last stage of a shifted plan.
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
    let row_t = (0..horizon)
        .map(|k| correction(&rows, &gain, &state[k]))
        .collect();
    Ok(Tube {
        safe: tube::curvature(problem, &state)?,
        disturbance: tube::diagonal(m),
        terminal: tube::diagonal(&terminal),
        last_box: tube::diagonal(&state[horizon]),
        half_width: m.to_vec(),
        gain,
        phi: bound,
        state,
        inputs,
        rows: row_t,
    })
}

/// `L ≥ |∂δ⁺/∂δ|` entrywise over the box `|δ_i| ≤ √X_ii + extra_i`, for
/// the set's linear law `u = ū + Kδ`: the closed loop's Lipschitz matrix
/// over the set's bounding box widened by `extra`.
pub fn closed_loop_lipschitz(
    map: &ControlAffine,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
    extra: &[f64],
) -> DMatrix<f64> {
    let n = set.center.len();
    let field = Field::of(map, n);
    // √X_ii from the float inverse of P, widened past its rounding.
    let half: Vec<f64> = (0..n)
        .map(|i| up(x[(i, i)].max(0.0).sqrt() * (1.0 + 1e-9) + extra[i]))
        .collect();
    let deviations: Vec<(f64, f64)> = half.iter().map(|h| (-h, *h)).collect();
    let mut l = DMatrix::zeros(n, n);
    for d in sampling::sub_boxes(&deviations, SET_CUTS) {
        let xs: Vec<Interval> = d
            .iter()
            .zip(&set.center)
            .map(|(d, c)| Interval::point(*c).add(*d))
            .collect();
        let us: Vec<Interval> = (0..set.input.len())
            .map(|j| {
                (0..n).fold(Interval::point(set.input[j]), |acc, i| {
                    acc.add(Interval::point(set.k[(j, i)]).mul(d[i]))
                })
            })
            .collect();
        for i in 0..n {
            for k in 0..n {
                let v = closed_entry(&field, &set.k, i, k, &xs, &us);
                l[(i, k)] = f64::max(l[(i, k)], v.mag());
            }
        }
    }
    l
}

/// The generators of the drift a first-stage disturbance leaves at the
/// end of a shifted plan that ended in the set, after the local law's
/// step: `diag(L d̄_{N−1})`, with `L` the closed loop's Lipschitz matrix
/// over the set's box widened by `d̄_{N−1}`.
pub fn terminal_generators(
    map: &ControlAffine,
    t: &Tube,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
) -> DMatrix<f64> {
    let n = set.center.len();
    let drift: Vec<f64> = (0..n)
        .map(|i| (0..t.terminal.ncols()).map(|j| t.terminal[(i, j)].abs()).sum())
        .collect();
    let l = closed_loop_lipschitz(map, set, x, &drift);
    tube::diagonal(&mul_up(&l, &drift))
}

/// The level `ρ²` a robust polynomial set's invariance certificate must
/// prove (`V(δ⁺) ≤ ρ²` on the set), so that the backup and terminal
/// conditions hold with `slack` to spare; `None` if the disturbance leaves
/// no room at any level.
pub fn needed_level(
    map: &ControlAffine,
    t: &Tube,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
    slack: f64,
) -> Option<f64> {
    let zero = DVector::zeros(set.center.len());
    let p = &set.x_inv;
    let backup = tube::max_norm(p, &zero, &t.disturbance);
    let terminal = tube::max_norm(p, &zero, &terminal_generators(map, t, set, x));
    let rho = 1.0 - backup.max(terminal) - slack;
    (rho > 0.0).then_some(rho * rho)
}

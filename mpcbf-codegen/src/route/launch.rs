//! The launch set of an island graph edge `j → k` (docs/routing.md,
//! "Arrival"): the largest level `ε` such that from **every** state of
//! `L = {x : (x − x̄_0)ᵀ P_j (x − x̄_0) ≤ ε}` the edge's launch plan from
//! its launch point `x̄_0`, corrected by `C_j`'s gain, verifies into `C_k`.
//! The launch point is `x̄_j`, or for an edge from an exit point a point on
//! the way there that the follower approaches ([`crate::route::approach`]).
//!
//! The plan `(x̄_t, ū_t)` starts at `x̄_0`. From `x_0 = x̄_0 + e_0`
//! the policy `u_t = ū_t + K_j e_t`, `e_t = x_t − x̄_t`, gives the error
//! map `e_{t+1} = F(x̄_t + e_t, ū_t + K_j e_t) − x̄_{t+1}`, a polynomial in
//! `e_t` expanded exactly: its linear part `J_t` and terms of degree ≥ 2
//! (none for linear dynamics). The error is kept as
//!
//! ```text
//! e_t = G_t z + d_t,   ‖z‖₂ ≤ √ε,   |d_t| ≤ ρ_t (entrywise),
//! G_0 = L⁻ᵀ (P_j = L Lᵀ),   ρ_0 = 0,
//! G_{t+1} = J_t G_t,   ρ_{t+1} = |J_t| ρ_t + Σ_{|α|≥2} |c_α| r_t^α + |c_0|,
//! ```
//!
//! with `r_t = √ε ‖rows of G_t‖ + ρ_t` the box around `e_t` and `c_0` the
//! rollout's rounding. A linear function `aᵀe_t` is then at most
//! `√ε ‖G_tᵀa‖ + |a|ᵀρ_t`, and a polynomial `g(x̄_t + e)` is at least
//! `g(x̄_t) − (that bound for ∇g) − Σ_{|α|≥2} |g_α| r_t^α` (its Taylor
//! expansion at `x̄_t`, exact). The checks, each with room `MIN_MARGIN`:
//! every input bound and row at stages `0 … N−1`, every safe-set
//! constraint at stages `1 … N`, and `h_k ≥ 0` at stage `N`.
//!
//! With a tube (a spec with a disturbance) every check is the tightened one
//! the runtime verifies (docs/robust.md): stage `t`'s inputs in
//! `[lo + T_t, hi − T_t]`, its rows `aᵀu + T_t(a) ≤ b`, and its safe-set
//! rows `g − Σ_l ē_{t,l} |∂_l g| − κ_t ≥ 0`, where `|∂_l g(x̄_t + e)|` is
//! bounded above over the error set as `|∂_l g(x̄_t)|` plus the bound of its
//! change (the same expansion). The claim stays one on the nominal model:
//! the tube only makes the checks stricter.
//!
//! Assumes: the plan verified from its launch point (the `route` pass's probe).
//! Guarantees: for the returned `ε`, every state of `L` has a plan into
//! `C_k` that passes the runtime's verification on the nominal model, the
//! one [`mpcbf_runtime`]'s follower builds.

use mpcbf_dsl::{Monomial, Polynomial};
use nalgebra::{DMatrix, DVector};

use crate::certify::certificate::MIN_MARGIN;
use crate::lower::{Lowered, Table};
use crate::route::graph::EdgePlan;

/// The smallest level tried: below it a launch set would take the local
/// law more steps to reach than any control period makes useful.
pub const MIN_LEVEL: f64 = 1e-9;

/// One stage's error map, expanded at the plan.
pub(crate) struct Stage {
    /// `J_t`, n×n.
    pub(crate) jac: DMatrix<f64>,
    /// Per state: `|c_α|` and `α` of every term of degree ≥ 2.
    pub(crate) higher: Vec<Vec<(f64, Vec<u32>)>>,
    /// Per state: `|c_0|`, how far the expansion's constant is from
    /// `x̄_{t+1}` (rounding).
    pub(crate) constant: Vec<f64>,
}

/// One stage's safe-set row, expanded at the plan's state: `g` and, with a
/// tube, its partial derivatives (for the tightening's `|∂_l g|`).
struct SafeRow {
    g: Polynomial,
    grad: Vec<Polynomial>,
}

/// The largest level `ε ≤ 1` of edge `j → k`'s launch set, or `None` when
/// not even [`MIN_LEVEL`] passes.
pub fn level(l: &Lowered, j: usize, k: usize, plan: &EdgePlan) -> Option<f64> {
    let d = l.dims;
    let (nx, nu, n) = (d.nx, d.nu, d.horizon);
    if plan.inputs.len() != n * nu || plan.states.len() != (n + 1) * nx {
        return None;
    }
    let set = &l.sets[j];
    let p = DMatrix::from_row_slice(nx, nx, &set.p);
    let gain = DMatrix::from_row_slice(nu, nx, &set.k);
    let chol = p.cholesky()?;
    let g0 = chol.l().transpose().try_inverse()?;
    let stages: Vec<Stage> = (0..n).map(|t| stage(l, &gain, plan, t)).collect();
    // Taylor expansions at the plan's states, of every safe-set row and of
    // the target set's h_k, computed once for all levels.
    let safe: Vec<Vec<SafeRow>> = (1..=n)
        .map(|t| {
            let x = &plan.states[t * nx..(t + 1) * nx];
            l.safe
                .iter()
                .map(|c| {
                    let g = table(&c.g, nx);
                    let grad = match l.tube {
                        Some(_) => (0..nx).map(|v| g.derivative(v).shift(x)).collect(),
                        None => Vec::new(),
                    };
                    SafeRow {
                        g: g.shift(x),
                        grad,
                    }
                })
                .collect()
        })
        .collect();
    let terminal = h_polynomial(l, k).shift(&plan.states[n * nx..]);
    let passes = |eps: f64| check(l, &gain, plan, &g0, &stages, &safe, &terminal, eps);
    // Halve from 1 to the first level that passes, then bisect between it
    // and its double: the margins shrink monotonically with ε.
    let mut eps = 1.0;
    while !passes(eps) {
        eps *= 0.5;
        if eps < MIN_LEVEL {
            return None;
        }
    }
    if eps < 1.0 {
        let (mut lo, mut hi) = (eps, 2.0 * eps);
        for _ in 0..12 {
            let mid = 0.5 * (lo + hi);
            if passes(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        eps = lo;
    }
    Some(eps)
}

/// Stage `t`'s error map `e ↦ F(x̄_t + e, ū_t + K e) − x̄_{t+1}`.
pub(crate) fn stage(l: &Lowered, gain: &DMatrix<f64>, plan: &EdgePlan, t: usize) -> Stage {
    let d = l.dims;
    let (nx, nu) = (d.nx, d.nu);
    let x = &plan.states[t * nx..(t + 1) * nx];
    let u = &plan.inputs[t * nu..(t + 1) * nu];
    let next = &plan.states[(t + 1) * nx..(t + 2) * nx];
    // The substitution (x, u) = (x̄_t + e, ū_t + K e), affine in e.
    let subs: Vec<Polynomial> = (0..nx)
        .map(|i| Polynomial::var(nx, i).add(&Polynomial::constant(nx, x[i])))
        .chain((0..nu).map(|i| {
            let mut p = Polynomial::constant(nx, u[i]);
            for c in 0..nx {
                p = p.add(&Polynomial::var(nx, c).scale(gain[(i, c)]));
            }
            p
        }))
        .collect();
    let maps: Vec<Polynomial> = match &l.map {
        Some(map) => map.step.iter().map(|f| compose(f, &subs, nx)).collect(),
        None => (0..nx)
            .map(|i| {
                let mut f = Polynomial::constant(nx, l.c_d[i]);
                let row = l.a_d[i * nx..(i + 1) * nx]
                    .iter()
                    .chain(&l.b_d[i * nu..(i + 1) * nu]);
                for (s, c) in subs.iter().zip(row) {
                    f = f.add(&s.scale(*c));
                }
                f
            })
            .collect(),
    };
    let mut jac = DMatrix::zeros(nx, nx);
    let mut higher = vec![Vec::new(); nx];
    let mut constant: Vec<f64> = next.iter().map(|v| -v).collect();
    for (i, f) in maps.iter().enumerate() {
        for (m, c) in f.terms() {
            match m.degree() {
                0 => constant[i] += c,
                1 => {
                    let v = m.0.iter().position(|&e| e == 1).unwrap_or(0);
                    jac[(i, v)] += c;
                }
                _ => higher[i].push((c.abs(), m.0.clone())),
            }
        }
    }
    Stage {
        jac,
        higher,
        constant: constant.iter().map(|c| c.abs()).collect(),
    }
}

/// Whether level `eps` passes every check (see the module's docs).
#[allow(clippy::too_many_arguments)]
fn check(
    l: &Lowered,
    gain: &DMatrix<f64>,
    plan: &EdgePlan,
    g0: &DMatrix<f64>,
    stages: &[Stage],
    safe: &[Vec<SafeRow>],
    terminal: &Polynomial,
    eps: f64,
) -> bool {
    let d = l.dims;
    let (nx, nu, n) = (d.nx, d.nu, d.horizon);
    // The tube's tightening of stage t: (T_t of input i, T_t of row r,
    // ē_{t,l}, κ_t of safe row i); zero without a tube.
    let tube = l.tube.as_ref();
    let input_tight = |t: usize, i: usize| tube.map_or(0.0, |b| b.inputs[t * nu + i]);
    let row_tight = |t: usize, r: usize| tube.map_or(0.0, |b| b.rows[t * d.n_rows + r]);
    let box_at = |t: usize| tube.map(|b| &b.state[t * nx..(t + 1) * nx]);
    let kappa = |t: usize, i: usize| tube.map_or(0.0, |b| b.safe[t * d.n_safe + i]);
    let root = eps.sqrt();
    let mut g = g0.clone();
    let mut rho = DVector::zeros(nx);
    for t in 0..=n {
        // The box around e_t.
        let r: Vec<f64> = (0..nx).map(|i| root * g.row(i).norm() + rho[i]).collect();
        let linear = |a: &DVector<f64>| root * (g.transpose() * a).norm() + a.abs().dot(&rho);
        if t < n {
            // Inputs ū_t + K e_t inside the box and the rows.
            let u = &plan.inputs[t * nu..(t + 1) * nu];
            for (i, ((u, lo), hi)) in u.iter().zip(&l.u_lower).zip(&l.u_upper).enumerate() {
                let reach = linear(&gain.row(i).transpose()) + input_tight(t, i);
                if !(u - reach - lo >= MIN_MARGIN && hi - u - reach >= MIN_MARGIN) {
                    return false;
                }
            }
            let rows = l.input_rows.chunks(nu).zip(&l.input_rows_rhs);
            for (ri, (row, rhs)) in rows.enumerate() {
                let a = DVector::from_row_slice(row);
                let value: f64 = a.iter().zip(u).map(|(a, u)| a * u).sum();
                let reach = linear(&(gain.transpose() * &a)) + row_tight(t, ri);
                if !(rhs - value - reach >= MIN_MARGIN) {
                    return false;
                }
            }
        }
        if t >= 1 {
            for (i, q) in safe[t - 1].iter().enumerate() {
                let mut value = lower_bound(&q.g, &linear, &r) - kappa(t, i);
                if let Some(e) = box_at(t) {
                    for (e, dg) in e.iter().zip(&q.grad) {
                        value -= e * upper_abs(dg, &linear, &r);
                    }
                }
                if !(value >= MIN_MARGIN) {
                    return false;
                }
            }
        }
        if t == n {
            return lower_bound(terminal, &linear, &r) >= MIN_MARGIN;
        }
        let s = &stages[t];
        let mut next_rho = s.jac.abs() * &rho;
        for i in 0..nx {
            next_rho[i] += s.constant[i]
                + s.higher[i]
                    .iter()
                    .map(|(c, m)| c * power(&r, m))
                    .sum::<f64>();
        }
        g = &s.jac * &g;
        rho = next_rho;
    }
    false
}

/// A lower bound of `q(e)` over the error set, `q` expanded at the plan.
fn lower_bound(q: &Polynomial, linear: &impl Fn(&DVector<f64>) -> f64, r: &[f64]) -> f64 {
    let (value, grad, rest) = split(q, r);
    value - linear(&grad) - rest
}

/// An upper bound of `|q(e)|` over the error set, `q` expanded at the plan.
fn upper_abs(q: &Polynomial, linear: &impl Fn(&DVector<f64>) -> f64, r: &[f64]) -> f64 {
    let (value, grad, rest) = split(q, r);
    value.abs() + linear(&grad) + rest
}

/// `q`'s constant, its linear part's coefficients, and the bound
/// `Σ_{|α|≥2} |q_α| r^α` of the rest over the box `|e| ≤ r`.
fn split(q: &Polynomial, r: &[f64]) -> (f64, DVector<f64>, f64) {
    let mut grad = DVector::zeros(r.len());
    let mut value = 0.0;
    let mut rest = 0.0;
    for (m, c) in q.terms() {
        match m.degree() {
            0 => value += c,
            1 => grad[m.0.iter().position(|&e| e == 1).unwrap_or(0)] += c,
            _ => rest += c.abs() * power(r, &m.0),
        }
    }
    (value, grad, rest)
}

/// `r^α`.
pub(crate) fn power(r: &[f64], alpha: &[u32]) -> f64 {
    r.iter()
        .zip(alpha)
        .map(|(r, &a)| r.powi(a as i32))
        .product()
}

/// The polynomial of a table over its first `nvars` variables.
fn table(t: &Table, nvars: usize) -> Polynomial {
    let mut p = Polynomial::zero(nvars);
    for (c, powers) in t.terms() {
        let mut e: Vec<u32> = powers.iter().map(|&e| u32::from(e)).collect();
        e.resize(nvars, 0);
        p.add_term(Monomial(e), c);
    }
    p
}

/// `h_k(x) = 1 − (x − x̄_k)ᵀ P_k (x − x̄_k)` as a polynomial.
fn h_polynomial(l: &Lowered, k: usize) -> Polynomial {
    let nx = l.dims.nx;
    let set = &l.sets[k];
    let delta: Vec<Polynomial> = (0..nx)
        .map(|i| Polynomial::var(nx, i).add(&Polynomial::constant(nx, -set.center[i])))
        .collect();
    let mut h = Polynomial::constant(nx, 1.0);
    for a in 0..nx {
        for b in 0..nx {
            h = h.sub(&delta[a].mul(&delta[b]).scale(set.p[a * nx + b]));
        }
    }
    h
}

/// `f(subs(e))` for a table `f` over `(x, u)` and affine substitutions.
fn compose(f: &Table, subs: &[Polynomial], nvars: usize) -> Polynomial {
    let mut out = Polynomial::zero(nvars);
    for (c, powers) in f.terms() {
        let mut term = Polynomial::constant(nvars, c);
        for (v, &e) in powers.iter().enumerate() {
            if e > 0 {
                term = term.mul(&subs[v].pow(u32::from(e)));
            }
        }
        out = out.add(&term);
    }
    out
}

/// Most law steps [`law_steps`] counts for a linear law before it gives up.
pub const MAX_LAW_STEPS: usize = 100_000;

/// `S_j(ε)`: the steps within which `C_j`'s local law takes every state of
/// `C_j` (`V_j ≤ 1`) into `V_j ≤ ε`, on the nominal model.
///
/// A linear law on linear dynamics: `δ_{t+1} = Φ δ_t + r` with
/// `Φ = A + B K` and the equilibrium's residual `r` (rounding, for a fixed
/// point), so `δ_t = Φᵗ δ_0 + Σ_{s<t} Φˢ r` and
/// `‖δ_t‖ ≤ √c_t ‖δ_0‖ + ‖r‖ Σ_{s<t} √c_s` in the `P_j` norm, with
/// `c_t = ‖P^{1/2} Φᵗ P^{−1/2}‖₂²`. `S` is the first `t` where that bound
/// squared is at most `ε (1 − 10⁻⁶)` ([`steps_of`]). This is much tighter
/// than the one-step rate of the contraction certificate, which
/// volume-maximizing synthesis leaves at `λ ≈ 1 − 10⁻⁶`. Any other law uses
/// the certificate's verified `V⁺ ≤ λ V + μ`
/// ([`crate::certify::certificate::Rate::steps_within`]).
pub fn law_steps(l: &Lowered, j: usize, eps: f64) -> Option<usize> {
    let set = &l.sets[j];
    if l.map.is_some() || set.law.is_some() {
        return set.facts.contraction.as_ref()?.steps_within(eps);
    }
    let drift = residual_norm(l, j, &set.center, &set.input)?;
    linear_steps(l, j, eps, false, drift)
}

/// `S_j(ε)` for a linear law on linear dynamics (see [`law_steps`]), from
/// `‖δ_0‖ ≤ 1` with the residual's norm `drift` (relative to the starting
/// radius); with `bounded`, `None` if the bound exceeds 1 on the way (the
/// error could leave its ball).
pub fn linear_steps(l: &Lowered, j: usize, eps: f64, bounded: bool, drift: f64) -> Option<usize> {
    let set = &l.sets[j];
    let (nx, nu) = (l.dims.nx, l.dims.nu);
    let p = DMatrix::from_row_slice(nx, nx, &set.p);
    let phi = DMatrix::from_row_slice(nx, nx, &l.a_d)
        + DMatrix::from_row_slice(nx, nu, &l.b_d) * DMatrix::from_row_slice(nu, nx, &set.k);
    let chol = p.cholesky()?;
    // ‖P^{1/2} Φᵗ P^{−1/2}‖ with P = L Lᵀ: ‖Lᵀ Φᵗ L⁻ᵀ‖.
    let lt = chol.l().transpose();
    let lt_inv = lt.clone().try_inverse()?;
    steps_of(&(&lt * phi * &lt_inv), eps, bounded, drift)
}

/// The first `t ≤ MAX_LAW_STEPS` with `(√c_t + drift Σ_{s<t} √c_s)² ≤
/// ε (1 − 10⁻⁶)`, `c_t = ‖qᵗ‖₂²`: the steps within which
/// `δ_{t+1} = q δ_t + r` (`‖r‖ ≤ drift`, Euclidean) takes the unit ball into
/// the ball of radius `√ε`. With `bounded`, `None` once the bound passes 1
/// before that.
pub fn steps_of(q: &DMatrix<f64>, eps: f64, bounded: bool, drift: f64) -> Option<usize> {
    let n = q.nrows();
    let mut m: DMatrix<f64> = DMatrix::identity(n, n);
    // Σ_{s<t} √c_s, the residual's accumulated reach.
    let mut reach = 0.0;
    for t in 0..=MAX_LAW_STEPS {
        let root = m.singular_values().max();
        let bound = root + drift * reach;
        if bound * bound <= eps * (1.0 - 1e-6) {
            return Some(t);
        }
        if bounded && !(bound <= 1.0) {
            return None;
        }
        reach += root;
        // Lᵀ Φ^{t+1} L⁻ᵀ = (Lᵀ Φ L⁻ᵀ)(Lᵀ Φᵗ L⁻ᵀ).
        m = q * m;
        if !m.iter().all(|v| v.is_finite()) {
            return None;
        }
    }
    None
}

/// An upper bound of `‖A x̄ + B ū + c − x̄‖_{P_j}`, the residual of the
/// reference `(x̄, ū)` in island `j`'s norm, for the exact stored numbers
/// ([`crate::certify::rigor::residual_bound`]).
pub fn residual_norm(l: &Lowered, j: usize, point: &[f64], input: &[f64]) -> Option<f64> {
    let (nx, nu) = (l.dims.nx, l.dims.nu);
    crate::certify::rigor::residual_bound(
        &DMatrix::from_row_slice(nx, nx, &l.a_d),
        &DMatrix::from_row_slice(nx, nu, &l.b_d),
        &l.c_d,
        point,
        input,
        &DMatrix::from_row_slice(nx, nx, &l.sets[j].p),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `δ_{t+1} = q δ_t + r` from `δ_0`, for `t` steps.
    fn rollout(q: &DMatrix<f64>, r: &DVector<f64>, d0: &DVector<f64>, t: usize) -> DVector<f64> {
        (0..t).fold(d0.clone(), |d, _| q * d + r)
    }

    /// A residual of 3·10⁻⁵ against a target radius of 10⁻⁴: the count
    /// without the residual term (14 steps) leaves the state at 1.2·10⁻⁴,
    /// outside; the count with it (15) is inside from every start of the
    /// unit ball, the worst (δ_0 along r) included.
    #[test]
    fn a_law_step_count_carries_the_equilibrium_residual() {
        let q = DMatrix::from_element(1, 1, 0.5);
        let r = DVector::from_element(1, 3e-5);
        let eps: f64 = 1e-8;
        let old = steps_of(&q, eps, false, 0.0).unwrap();
        let new = steps_of(&q, eps, false, 3e-5).unwrap();
        assert_eq!((old, new), (14, 15));
        let worst = DVector::from_element(1, 1.0);
        assert!(
            rollout(&q, &r, &worst, old).norm() > eps.sqrt(),
            "the old count was right"
        );
        for s in [-1.0, -0.5, 0.0, 0.5, 1.0] {
            let d = rollout(&q, &r, &DVector::from_element(1, s), new);
            assert!(
                d.norm() <= eps.sqrt(),
                "δ_0 = {s}: |δ_{new}| = {}",
                d.norm()
            );
        }
    }

    /// A rotating, contracting 2-D law with a residual in every direction:
    /// every start on the unit circle is within `√ε` after the count.
    #[test]
    fn the_count_holds_for_a_rotating_law_from_every_start() {
        let (c, s) = (0.8 * 0.6f64.cos(), 0.8 * 0.6f64.sin());
        let q = DMatrix::from_row_slice(2, 2, &[c, -s, s, c]);
        let eps = 1e-6;
        for angle in 0..16 {
            let a = angle as f64 * std::f64::consts::PI / 8.0;
            let r = DVector::from_row_slice(&[2e-5 * a.cos(), 2e-5 * a.sin()]);
            let t = steps_of(&q, eps, true, r.norm()).unwrap();
            for start in 0..32 {
                let b = start as f64 * std::f64::consts::PI / 16.0;
                let d0 = DVector::from_row_slice(&[b.cos(), b.sin()]);
                assert!(rollout(&q, &r, &d0, t).norm() <= eps.sqrt());
            }
        }
    }
}

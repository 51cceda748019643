//! The warm step (docs/runtime.md, "The warm step"): a subproblem solved
//! on the last step's active set, over Riccati factors of the cost alone
//! that stay valid from step to step, and kept only if it passes the
//! interior point's own convergence test.
//!
//! While the constraints that bind stay the same, the subproblem's optimum
//! is that of an equality-constrained QP. With time-invariant dynamics and
//! a fixed cost Hessian the unconstrained problem's Riccati factors do not
//! change between steps, so they are computed once ([`WarmAreas`], keyed by
//! the caller) and each warm step costs back-substitutions:
//!
//! - `U₀`, the unconstrained optimum from `x_0`: one backward pass of the
//!   linear terms and one forward rollout;
//! - per active constraint `a` (stage `k_a`, gradient `J_a`), its response
//!   `D_a = −H⁻¹J_aᵀ`, one more pass each, and the Gram matrix
//!   `G_ba = −J_b D_a = J_b H⁻¹ J_aᵀ`;
//! - the multipliers `λ = G⁻¹ c_A(U₀)` (a Cholesky of `G`) and the plan,
//!   the unconstrained solve with `Σ λ_a J_a` added to the linear terms.
//!
//! Only constraints linear in the plan take part: input bounds, affine
//! rows and tangent halfspaces ([`Stages::constant_row`]), for which the
//! linearization is exact. A curved row in the active set (the terminal
//! ellipsoid, an exact concave safe-set row) refuses the step.
//!
//! **Accepted only at the optimum.** The candidate is written into the
//! solve's work areas as an interior-point iterate (slacks `max(−c, 0)`,
//! duals `λ` on the active constraints and zero elsewhere) and must pass
//! [`super::iterate::converged`], the test every interior-point solution
//! passes: the primal residual (every row and bound, curved ones exactly,
//! feasible to `tol`), the dual residual (stationarity of the Lagrangian,
//! recomputed through the adjoint recursion from the costs as posed, not
//! from the cached factors) and the gap. Every multiplier must be
//! nonnegative. The subproblem is convex, so such a point is its optimum
//! to the interior point's tolerances: the same plan, not a cheaper one. A
//! negative multiplier drops its constraint and a violated linear one
//! joins, for at most [`WARM_ROUNDS`] solves; then the step is refused and
//! the caller runs the interior point.

use super::iterate::converged;
use super::residuals::{eval_all, objective, rollout_with, stage_gradients};
use super::step::primal_residuals;
use super::work_areas::View;
use super::{
    Duals, Dynamics, Generic, Outcome, Problem, Settings, Shape, SolveSizes, Stages, Termination,
    Work, cost_of, jac_row, pattern, total,
};
use crate::dense::{amax, dot};
use crate::layout::layout;

/// The most constraints a warm step holds active; with more it is refused.
pub const MAX_ACTIVE: usize = 16;

/// The most solves of one warm step: the first on the guessed active set,
/// then one per change (a constraint dropped or added).
pub const WARM_ROUNDS: usize = 3;

/// The sizes the warm step's areas depend on: the solver's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WarmSizes {
    /// States (the solver's `ξ`).
    pub nx: usize,
    /// Inputs.
    pub nu: usize,
    /// Horizon.
    pub n: usize,
}

impl WarmSizes {
    /// The sizes for a solver shape.
    #[inline(always)]
    pub const fn of(s: Shape) -> Self {
        WarmSizes {
            nx: s.nx,
            nu: s.nu,
            n: s.n,
        }
    }
}

layout! {
    /// The warm step's memory, kept by the caller between steps: the
    /// factors of the unconstrained problem and the active set's data.
    pub struct WarmAreas<'a>, offsets WarmAt, sizes WarmSizes { nx, nu, n } {
        /// The caller's key of the factors below (its bits); 0: none.
        key: 1,
        /// The gains `K_k` (`nu × nx` each) of the unconstrained problem.
        gain: n * nu * nx,
        /// The Cholesky factors of `R + BᵀP_{k+1}B`, `1/L_ii` on the diagonal.
        chol: n * nu * nu,
        /// `P_{k+1} c`, the cost-to-go's part of the dynamics' offset.
        pc: n * nx,
        /// The point the constraints are linearized at, `Ū`: its states.
        xbar: (n + 1) * nx,
        /// The model's unconstrained optimum `U₀` at `Ū`: its inputs.
        u0: n * nu,
        /// Its states.
        x0s: (n + 1) * nx,
        /// The active constraints: an index into the rows (below `p`) or
        /// `p + b` for bound entry `b`, as exact small integers.
        code: MAX_ACTIVE,
        /// Each active constraint's stage.
        stage: MAX_ACTIVE,
        /// Each one's value at `Ū`.
        cbar: MAX_ACTIVE,
        /// Each one's gradient in `(ξ_k, u_k)`.
        grad: MAX_ACTIVE * (nx + nu),
        /// The Gram matrix `G`, row stride [`MAX_ACTIVE`]: kept across a
        /// warm step's rounds, where only the columns of constraints new
        /// to the set or curved (whose gradients moved) are recomputed.
        gram: MAX_ACTIVE * MAX_ACTIVE,
        /// Its Cholesky factor, packed.
        gfac: MAX_ACTIVE * MAX_ACTIVE,
        /// Per active constraint, 1 while its column of `gram` is current.
        fresh: MAX_ACTIVE,
        /// Per active constraint, 1 if it is a curved row.
        bent: MAX_ACTIVE,
        /// The multipliers.
        lam: MAX_ACTIVE,
        /// A response's states.
        rx: (n + 1) * nx,
        /// A response's inputs.
        ru: n * nu,
        /// Feedforward terms of a backward pass.
        ff: n * nu,
        /// Linear state terms of a pass.
        lx: (n + 1) * nx,
        /// Linear input terms of a pass.
        lu: n * nu,
        /// The cost-to-go's linear term.
        pv: nx,
        /// Scratch of state length.
        tv: nx,
        /// Scratch of input length.
        tu: nu,
    }
}

/// Floats of the warm step's memory for a shape.
pub const fn warm_len(s: Shape) -> usize {
    WarmAreas::len(WarmSizes::of(s))
}

/// Why a warm step was not kept; the caller then runs the interior point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Dynamics that vary along the horizon, or areas of another shape:
    /// no factors to keep.
    NotApplicable,
    /// A curved constraint (the terminal ellipsoid, an exact concave row)
    /// is active, or would have to become active.
    Curved,
    /// More than [`MAX_ACTIVE`] constraints active.
    TooMany,
    /// The factorization or the Gram matrix was not positive definite (the
    /// active constraints' gradients are dependent), or a value not finite.
    Singular,
    /// After [`WARM_ROUNDS`] solves the candidate still failed the
    /// convergence test or had a negative multiplier.
    NotOptimal,
}

/// How a warm step ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Warm {
    /// The optimum: the inputs are in the caller's `u`, the iterate in the
    /// work (read by [`Work::states`], [`Work::duals`] as after a solve);
    /// `iterations` counts the solves on an active set.
    Accepted(Outcome),
    /// Not kept, and why.
    Refused(Refusal),
}

/// The warm step for `problem`, from the inputs `u` (the shifted plan) and
/// the duals `start` (the plan's, shifted), whose active constraints (dual
/// above slack) it assumes bind. `cache` holds [`warm_len`] floats kept
/// between calls; `key` (nonzero) names the cost Hessian and dynamics its
/// factors belong to: a different key refactors. A stale key costs only
/// the step: the convergence test reads the costs as posed.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn warm_step<P: Stages>(
    problem: Problem<'_, P>,
    w: &mut Work<'_>,
    cache: &mut [f64],
    key: u64,
    u: &mut [f64],
    settings: &Settings,
    start: Duals<'_>,
) -> Warm {
    warm_step_with(problem, w, cache, key, u, settings, start, false)
}

/// [`warm_step`] with its factors spoiled after they are computed or
/// found (every gain scaled, as a stale cache would have them): the lab's
/// `WarmFault::StaleFactors`, which the convergence test must refuse.
#[cfg(feature = "lab")]
#[allow(clippy::too_many_arguments)]
pub fn warm_step_spoiled<P: Stages>(
    problem: Problem<'_, P>,
    w: &mut Work<'_>,
    cache: &mut [f64],
    key: u64,
    u: &mut [f64],
    settings: &Settings,
    start: Duals<'_>,
) -> Warm {
    warm_step_with(problem, w, cache, key, u, settings, start, true)
}

// Not inlined: one call per step, and a function boundary keeps the step's
// own index checks provable (tests/panic-check).
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn warm_step_with<P: Stages>(
    problem: Problem<'_, P>,
    w: &mut Work<'_>,
    cache: &mut [f64],
    key: u64,
    u: &mut [f64],
    settings: &Settings,
    start: Duals<'_>,
    spoil: bool,
) -> Warm {
    let Problem {
        dynamics,
        stages: prob,
        x0,
        lo,
        hi,
    } = problem;
    let s = prob.shape();
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    let nv = n * nu;
    let refuse = Warm::Refused(Refusal::NotApplicable);
    if dynamics.varying || nx == 0 || nu == 0 || key == 0 {
        return refuse;
    }
    if s.na > nx || nx != w.s.nx || nu != w.s.nu || n != w.s.n || s.p > w.s.p {
        return refuse;
    }
    let Some(p) = total(prob, s) else {
        return refuse;
    };
    let (Some(x0), Some(lo), Some(hi), Some(u), Some(dy)) = (
        x0.get(..nx),
        lo.get(..nv),
        hi.get(..nv),
        u.get_mut(..nv),
        dynamics.fit::<false>(nx, nu, n),
    ) else {
        return refuse;
    };
    if start.s.len() != p || start.z.len() != p || start.zb.len() != 2 * nv {
        return refuse;
    }
    let Some((mut a, _)) = WarmAreas::carve(cache, WarmSizes::of(s)) else {
        return refuse;
    };
    w.p = p;
    let Some((mut v, _)) = View::carve(w.buf, SolveSizes::of(s, p)) else {
        return refuse;
    };
    let v = &mut v;
    if pattern::sparse(s) {
        pattern::build(dy.a, dy.b, s, v.mar, v.mac, v.mbr, v.mbc);
    }
    // The guessed active set, read off the start (dual above slack), and
    // refused before any work if it is too large.
    let mut count = 0;
    for i in 0..p + 2 * nv {
        let (slack, dual) = if i < p {
            (
                start.s.get(i).copied().unwrap_or(0.0),
                start.z.get(i).copied().unwrap_or(0.0),
            )
        } else {
            let b = i - p;
            let room = bound_value(lo, hi, u, b, nv).map_or(0.0, |c| -c);
            (room, start.zb.get(b).copied().unwrap_or(0.0))
        };
        if dual > slack {
            if let Err(r) = admit(prob, s, &mut a, count, i, p) {
                return Warm::Refused(r);
            }
            count += 1;
        }
    }
    if !factors(prob, s, &dy, &mut a, v, key) {
        return Warm::Refused(Refusal::Singular);
    }
    if spoil {
        for g in a.gain.iter_mut() {
            *g *= 1.5;
        }
    }
    // The point the constraints are linearized at starts at the shifted
    // plan; the unconstrained optimum does not depend on it.
    rollout_with::<Generic, false>(&dy, s, x0, u, v.xs, None, false);
    if !eval_all(prob, s, v.xs, u, v.c, v.jac, v.one, true) {
        return refuse;
    }
    if !unconstrained(prob, s, &dy, &mut a, x0, u, true, false) {
        return Warm::Refused(Refusal::Singular);
    }
    rounds(prob, s, &dy, &mut a, v, (x0, lo, hi), u, settings, count, p)
}

/// The factors the warm step solves with: the cached ones of the cost
/// alone, refactored if `key` is not theirs. Curved rows keep only their
/// gradients: the model's Hessian is the cost's, so its rounds converge
/// to the optimum linearly, not quadratically (docs/runtime.md, "The
/// warm step", says why that is the cheaper trade).
#[inline(always)]
fn factors<P: Stages>(
    prob: &P,
    s: Shape,
    dy: &Dynamics<'_>,
    a: &mut WarmAreas<'_>,
    v: &mut View<'_>,
    key: u64,
) -> bool {
    let bits = f64::from_bits(key);
    if a.key.first().map(|k| k.to_bits()) == Some(bits.to_bits()) {
        return true;
    }
    a.key.fill(0.0);
    if !factor(prob, s, dy, a, v) {
        return false;
    }
    a.key.fill(bits);
    true
}

/// The warm step's solves, from the guessed active set of `count`
/// constraints at the point in `u` (evaluated in `v`): each linearizes at
/// the last point, solves, and writes the candidate as an iterate for the
/// convergence test; then a negative multiplier leaves the set, or the most
/// violated constraint joins it, or (curved rows only) the next round
/// re-linearizes at the candidate, a step of sequential quadratic
/// programming whose fixed point is the optimum.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn rounds<P: Stages>(
    prob: &mut P,
    s: Shape,
    dy: &Dynamics<'_>,
    a: &mut WarmAreas<'_>,
    v: &mut View<'_>,
    (x0, lo, hi): (&[f64], &[f64], &[f64]),
    u: &mut [f64],
    settings: &Settings,
    mut count: usize,
    p: usize,
) -> Warm {
    let nv = s.n * s.nu;
    let refuse = Warm::Refused(Refusal::NotApplicable);
    let gscale = 1.0 + super::residuals::cost_scale(prob, s);
    let dual_tol = settings.tol * gscale;
    for round in 0..WARM_ROUNDS {
        linearize(s, a, v, (lo, hi), u, count, p);
        if !solve_active(prob, s, dy, a, x0, u, count) {
            return Warm::Refused(Refusal::Singular);
        }
        // The candidate as an interior-point iterate.
        rollout_with::<Generic, false>(dy, s, x0, u, v.xs, None, false);
        if !eval_all(prob, s, v.xs, u, v.c, v.jac, v.one, true) {
            return refuse;
        }
        as_iterate(v, a, count, p, u, lo, hi);
        if !stage_gradients(prob, s, v, u) {
            return refuse;
        }
        primal_residuals(v, u, lo, hi);
        let rows = p + 2 * nv;
        let mu = (dot(v.sl, v.z) + dot(v.sb, v.zb)) / rows as f64;
        let pres = amax(v.rp).max(amax(v.rpb));
        if !mu.is_finite() || !pres.is_finite() {
            return Warm::Refused(Refusal::Singular);
        }
        let least = least_multiplier(a, count);
        let signs = least.is_none_or(|(_, l)| l >= -dual_tol);
        match converged::<P, false>(dy, prob, s, v, u, settings, mu, pres, gscale, rows, false) {
            None => return Warm::Refused(Refusal::Singular),
            Some(true) if signs => {
                return Warm::Accepted(Outcome {
                    termination: Termination::Converged,
                    iterations: round + 1,
                    objective: objective(prob, s, v.xs, u),
                });
            }
            Some(_) => {}
        }
        // A negative multiplier leaves; else the most violated row joins;
        // else the next round re-linearizes.
        if let Some((at, l)) = least
            && l < -dual_tol
        {
            remove(a, count, at, s);
            count -= 1;
        } else if let Some(i) = most_violated(v, a, count, p, settings.tol) {
            match admit(prob, s, a, count, i, p) {
                Ok(_) => count += 1,
                Err(r) => return Warm::Refused(r),
            }
        }
    }
    Warm::Refused(Refusal::NotOptimal)
}

/// Linearizes the active constraints at the point in `u` (states in
/// `v.xs`, rows evaluated in `v.c`, `v.jac`): each one's gradient and
/// value, and the point's states into `xbar`.
#[inline(always)]
fn linearize(
    s: Shape,
    a: &mut WarmAreas<'_>,
    v: &View<'_>,
    (lo, hi): (&[f64], &[f64]),
    u: &[f64],
    count: usize,
    p: usize,
) {
    let (nx, nu, nw) = (s.nx, s.nu, s.nx + s.nu);
    let nv = s.n * nu;
    a.xbar.copy_from_slice(v.xs);
    for i in 0..count {
        let code = a.code.get(i).copied().unwrap_or(f64::NAN) as usize;
        let (Some(g), Some(c)) = (a.grad.get_mut(i * nw..(i + 1) * nw), a.cbar.get_mut(i)) else {
            return;
        };
        if code < p {
            copy_row(v.jac, code, s, g);
            *c = v.c.get(code).copied().unwrap_or(f64::NAN);
        } else {
            let b = code - p;
            g.fill(0.0);
            if let Some(slot) = g.get_mut(nx + (b % nv.max(1)) % nu) {
                *slot = if b < nv { -1.0 } else { 1.0 };
            }
            *c = bound_value(lo, hi, u, b, nv).unwrap_or(f64::NAN);
        }
    }
}

/// Bound entry `b`'s value at `u`: `lo − u` (b below `nv`) or `u − hi`.
#[inline(always)]
fn bound_value(lo: &[f64], hi: &[f64], u: &[f64], b: usize, nv: usize) -> Option<f64> {
    if b < nv {
        Some(lo.get(b)? - u.get(b)?)
    } else {
        Some(u.get(b - nv)? - hi.get(b - nv)?)
    }
}

/// Adds constraint `i` (a row below `p`, else bound entry `i − p`) as the
/// `count`-th active one, with its stage; `Ok(true)` if it is a curved row
/// (its gradient changes with the point). Gradients and values are read at
/// each linearization ([`linearize`]).
#[inline(always)]
fn admit<P: Stages>(
    prob: &P,
    s: Shape,
    a: &mut WarmAreas<'_>,
    count: usize,
    i: usize,
    p: usize,
) -> Result<bool, Refusal> {
    let nu = s.nu;
    if count >= MAX_ACTIVE {
        return Err(Refusal::TooMany);
    }
    let (Some(code), Some(stage), Some(fresh), Some(bent)) = (
        a.code.get_mut(count),
        a.stage.get_mut(count),
        a.fresh.get_mut(count),
        a.bent.get_mut(count),
    ) else {
        return Err(Refusal::TooMany);
    };
    *code = i as f64;
    *fresh = 0.0;
    *bent = 0.0;
    if i >= p {
        let nv = s.n * nu;
        *stage = ((i - p) % nv.max(1) / nu) as f64;
        return Ok(false);
    }
    let mut off = 0;
    for k in 0..=s.n {
        let m = prob.count(k);
        if i < off + m {
            *stage = k as f64;
            let curved = !prob.constant_row(k, i - off);
            *bent = if curved { 1.0 } else { 0.0 };
            return Ok(curved);
        }
        off += m;
    }
    Err(Refusal::NotApplicable)
}

/// Row `i`'s gradient from the evaluated Jacobian, into `g`.
#[inline(always)]
fn copy_row(jac: &[f64], i: usize, s: Shape, g: &mut [f64]) {
    if let Some((rx, ru)) = jac_row(jac, i, s.nx, s.nu) {
        for (g, r) in g.iter_mut().zip(rx.iter().chain(ru)) {
            *g = *r;
        }
    }
}

/// Removes active constraint `at` of `count`, moving the last into its place.
#[inline(always)]
fn remove(a: &mut WarmAreas<'_>, count: usize, at: usize, s: Shape) {
    let nw = s.nx + s.nu;
    let last = count - 1;
    for area in [
        &mut *a.code,
        &mut *a.stage,
        &mut *a.cbar,
        &mut *a.fresh,
        &mut *a.bent,
    ] {
        if let Some(v) = area.get(last).copied()
            && let Some(slot) = area.get_mut(at)
        {
            *slot = v;
        }
    }
    if at != last {
        // G's row and column `last` move to `at`.
        for r in 0..count {
            let v = a
                .gram
                .get(r * MAX_ACTIVE + last)
                .copied()
                .unwrap_or(f64::NAN);
            set(a.gram, r * MAX_ACTIVE + at, v);
        }
        for c in 0..count {
            let v = a
                .gram
                .get(last * MAX_ACTIVE + c)
                .copied()
                .unwrap_or(f64::NAN);
            set(a.gram, at * MAX_ACTIVE + c, v);
        }
        let (head, tail) = a.grad.split_at_mut((last * nw).min(a.grad.len()));
        if let (Some(dst), Some(src)) = (head.get_mut(at * nw..(at + 1) * nw), tail.get(..nw)) {
            dst.copy_from_slice(src);
        }
    }
}

/// The most negative multiplier, if any constraint is active.
#[inline(always)]
fn least_multiplier(a: &WarmAreas<'_>, count: usize) -> Option<(usize, f64)> {
    a.lam
        .iter()
        .take(count)
        .copied()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(&y.1))
}

/// The most violated constraint not active (beyond the primal tolerance),
/// from the iterate's residuals.
#[inline(always)]
fn most_violated(
    v: &View<'_>,
    a: &WarmAreas<'_>,
    count: usize,
    p: usize,
    tol: f64,
) -> Option<usize> {
    let bar = tol * (1.0 + amax(v.c));
    let active = |i: usize| a.code.iter().take(count).any(|c| *c == i as f64);
    let rows = v.rp.iter().chain(v.rpb.iter()).copied().enumerate();
    let worst = rows
        .filter(|(i, r)| *r > bar && !active(*i))
        .max_by(|x, y| x.1.total_cmp(&y.1))?;
    // `rp` covers the rows, `rpb` the bounds after them: codes agree.
    (worst.0 < p + v.rpb.len()).then_some(worst.0)
}

/// Writes the candidate as an iterate: slacks `max(−c, 0)` (so the primal
/// residual is the violation), duals the multipliers of the active
/// constraints (clipped at zero; the sign is checked apart) and zero
/// elsewhere, bound slacks the room to each bound.
#[inline(always)]
fn as_iterate(
    v: &mut View<'_>,
    a: &WarmAreas<'_>,
    count: usize,
    p: usize,
    u: &[f64],
    lo: &[f64],
    hi: &[f64],
) {
    for (sl, c) in v.sl.iter_mut().zip(v.c.iter()) {
        *sl = if *c < 0.0 { -c } else { 0.0 };
    }
    v.z.fill(0.0);
    v.zb.fill(0.0);
    for (code, lam) in a.code.iter().zip(a.lam.iter()).take(count) {
        let i = *code as usize;
        let z = if *lam > 0.0 { *lam } else { 0.0 };
        let slot = if i < p {
            v.z.get_mut(i)
        } else {
            v.zb.get_mut(i - p)
        };
        if let Some(slot) = slot {
            *slot = z;
        }
    }
    let nv = u.len();
    let (sl, sh) = v.sb.split_at_mut(nv.min(v.sb.len()));
    for ((((sl, sh), u), lo), hi) in sl.iter_mut().zip(sh).zip(u).zip(lo).zip(hi) {
        *sl = (u - lo).max(0.0);
        *sh = (hi - u).max(0.0);
    }
}

/// The Riccati factors of the unconstrained problem: `P_N = Q_N`, then per
/// stage `R̃ = R + BᵀPB` (factored), `K = −R̃⁻¹(Mᵀ + BᵀPA)`,
/// `P ← Q + AᵀPA + (Mᵀ + BᵀPA)ᵀK`; and `P_{k+1}c`. Scratch from the
/// solve's areas. `false` if some `R̃` is not positive definite. It runs
/// when the key changes, not every step, so it is written for clarity
/// with every index checked.
#[inline(always)]
fn factor<P: Stages>(
    prob: &P,
    s: Shape,
    dy: &Dynamics<'_>,
    a: &mut WarmAreas<'_>,
    v: &mut View<'_>,
) -> bool {
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    let at = |m: &[f64], i: usize| m.get(i).copied().unwrap_or(f64::NAN);
    let Some(last) = cost_of(prob, s, n) else {
        return false;
    };
    v.pm.copy_from_slice(last.q);
    for k in (0..n).rev() {
        let (Some(c), Some(gain), Some(chol), Some(pc)) = (
            cost_of(prob, s, k),
            a.gain.get_mut(k * nu * nx..(k + 1) * nu * nx),
            a.chol.get_mut(k * nu * nu..(k + 1) * nu * nu),
            a.pc.get_mut(k * nx..(k + 1) * nx),
        ) else {
            return false;
        };
        // PA, PB, Pc with P = P_{k+1}.
        for i in 0..nx {
            let row = |j: usize, m: &[f64], w: usize| -> f64 {
                (0..nx)
                    .map(|l| at(v.pm, i * nx + l) * at(m, l * w + j))
                    .sum()
            };
            for j in 0..nx {
                let x = row(j, dy.a, nx);
                set(v.pa, i * nx + j, x);
            }
            for j in 0..nu {
                let x = row(j, dy.b, nu);
                set(v.pb, i * nu + j, x);
            }
            set(pc, i, row(0, dy.c, 1));
        }
        // R̃ = R + BᵀPB, R̃ux = Mᵀ + BᵀPA.
        for i in 0..nu {
            for j in 0..nu {
                let bpb: f64 = (0..nx)
                    .map(|l| at(dy.b, l * nu + i) * at(v.pb, l * nu + j))
                    .sum();
                set(chol, i * nu + j, at(c.r, i * nu + j) + bpb);
            }
            for j in 0..nx {
                let bpa: f64 = (0..nx)
                    .map(|l| at(dy.b, l * nu + i) * at(v.pa, l * nx + j))
                    .sum();
                set(v.rux, i * nx + j, at(c.m, j * nu + i) + bpa);
            }
        }
        if !cholesky_checked(chol, nu) {
            return false;
        }
        // K = −R̃⁻¹R̃ux, column by column.
        for j in 0..nx {
            for i in 0..nu {
                let x = at(v.rux, i * nx + j);
                set(v.rt, i, x);
            }
            solve_checked(chol, nu, v.rt.get_mut(..nu).unwrap_or(&mut []));
            for i in 0..nu {
                set(gain, i * nx + j, -at(v.rt, i));
            }
        }
        // P_k = Q + AᵀPA + R̃uxᵀK, symmetrized.
        for i in 0..nx {
            for j in 0..nx {
                let apa: f64 = (0..nx)
                    .map(|l| at(dy.a, l * nx + i) * at(v.pa, l * nx + j))
                    .sum();
                let rk: f64 = (0..nu)
                    .map(|l| at(v.rux, l * nx + i) * at(gain, l * nx + j))
                    .sum();
                set(v.pn, i * nx + j, at(c.q, i * nx + j) + apa + rk);
            }
        }
        for i in 0..nx {
            for j in 0..nx {
                let x = 0.5 * (at(v.pn, i * nx + j) + at(v.pn, j * nx + i));
                set(v.pm, i * nx + j, x);
            }
        }
    }
    v.pm.iter().all(|x| x.is_finite())
}

/// `m[i] = x` if `i` is in range.
#[inline(always)]
fn set(m: &mut [f64], i: usize, x: f64) {
    if let Some(slot) = m.get_mut(i) {
        *slot = x;
    }
}

/// One backward pass of linear terms `lx` (state, per stage) and `lu`
/// (input) over the cached factors, into the feedforward terms `ff`;
/// `offset` adds the dynamics' offset `c`; the terms above stage `top`
/// must be zero (a response), and with `top < N` so must the offset. Then `p_N = lx_N` and per stage
/// `t = p + P c`, `r = lu + Bᵀt`, `ff = −R̃⁻¹r`, `p ← lx + Aᵀt + Kᵀr`.
#[inline(always)]
fn backward_pass(s: Shape, dy: &Dynamics<'_>, a: &mut WarmAreas<'_>, offset: bool, top: usize) {
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    // Above `top` every linear term is zero: so are the cost-to-go's
    // linear term and the feedforward terms (no offset then).
    if top >= n {
        if let Some(last) = a.lx.get(n * nx..(n + 1) * nx) {
            a.pv.copy_from_slice(last);
        }
    } else {
        a.pv.fill(0.0);
        if let Some(ff) = a.ff.get_mut((top + 1) * nu..) {
            ff.fill(0.0);
        }
    }
    for k in (0..n.min(top + 1)).rev() {
        let (Some(gain), Some(chol), Some(pc), Some(lx), Some(lu), Some(ff)) = (
            a.gain.get(k * nu * nx..(k + 1) * nu * nx),
            a.chol.get(k * nu * nu..(k + 1) * nu * nu),
            a.pc.get(k * nx..(k + 1) * nx),
            a.lx.get(k * nx..(k + 1) * nx),
            a.lu.get(k * nu..(k + 1) * nu),
            a.ff.get_mut(k * nu..(k + 1) * nu),
        ) else {
            return;
        };
        for ((t, p), c) in a.tv.iter_mut().zip(a.pv.iter()).zip(pc) {
            *t = if offset { p + c } else { *p };
        }
        for (j, r) in a.tu.iter_mut().enumerate() {
            let mut acc = lu.get(j).copied().unwrap_or(0.0);
            for (row, t) in dy.b.chunks_exact(nu).zip(a.tv.iter()) {
                acc += row.get(j).copied().unwrap_or(0.0) * t;
            }
            *r = acc;
        }
        for (f, r) in ff.iter_mut().zip(a.tu.iter()) {
            *f = -r;
        }
        solve_checked(chol, nu, ff);
        for (i, p) in a.pv.iter_mut().enumerate() {
            let mut acc = lx.get(i).copied().unwrap_or(0.0);
            for (row, t) in dy.a.chunks_exact(nx).zip(a.tv.iter()) {
                acc += row.get(i).copied().unwrap_or(0.0) * t;
            }
            for (row, r) in gain.chunks_exact(nx).zip(a.tu.iter()) {
                acc += row.get(i).copied().unwrap_or(0.0) * r;
            }
            *p = acc;
        }
    }
}

/// The forward pass `u_k = K_k ξ_k + ff_k`, `ξ_{k+1} = Aξ_k + Bu_k (+ c)`
/// from `x0` (zero when `x0` is empty) into `xs` and `us`, up to stage
/// `stop` (its state, and its input below N).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn forward_pass(
    s: Shape,
    dy: &Dynamics<'_>,
    gain: &[f64],
    ff: &[f64],
    x0: &[f64],
    xs: &mut [f64],
    us: &mut [f64],
    offset: bool,
    stop: usize,
) {
    let (nx, nu) = (s.nx, s.nu);
    let n = s.n.min(stop + 1);
    if let Some(first) = xs.get_mut(..nx) {
        for (i, x) in first.iter_mut().enumerate() {
            *x = x0.get(i).copied().unwrap_or(0.0);
        }
    }
    for k in 0..n {
        let (Some(g), Some(f)) = (
            gain.get(k * nu * nx..(k + 1) * nu * nx),
            ff.get(k * nu..(k + 1) * nu),
        ) else {
            return;
        };
        let (head, tail) = xs.split_at_mut(((k + 1) * nx).min(xs.len()));
        let (Some(xk), Some(next), Some(uk)) = (
            head.get(k * nx..),
            tail.get_mut(..nx),
            us.get_mut(k * nu..(k + 1) * nu),
        ) else {
            return;
        };
        for ((u, row), f) in uk.iter_mut().zip(g.chunks_exact(nx)).zip(f) {
            *u = f + dot(row, xk);
        }
        for (((x, arow), brow), c) in next
            .iter_mut()
            .zip(dy.a.chunks_exact(nx))
            .zip(dy.b.chunks_exact(nu))
            .zip(dy.c)
        {
            *x = dot(arow, xk) + dot(brow, uk) + if offset { *c } else { 0.0 };
        }
    }
}

/// The unconstrained optimum from `x0`, into `u0` and `x0s` (`to_x0s`) or
/// `u`: the cost's linear terms, and with `extra` the active constraints'
/// gradients weighted by `lam`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn unconstrained<P: Stages>(
    prob: &P,
    s: Shape,
    dy: &Dynamics<'_>,
    a: &mut WarmAreas<'_>,
    x0: &[f64],
    u: &mut [f64],
    to_x0s: bool,
    extra: bool,
) -> bool {
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    for k in 0..=n {
        let Some(c) = cost_of(prob, s, k) else {
            return false;
        };
        if let Some(lx) = a.lx.get_mut(k * nx..(k + 1) * nx) {
            lx.copy_from_slice(c.qv);
        }
        if k < n
            && let Some(lu) = a.lu.get_mut(k * nu..(k + 1) * nu)
        {
            lu.copy_from_slice(c.rv);
        }
    }
    if extra {
        let count = a.code.len().min(a.lam.len());
        for i in 0..count {
            let l = a.lam.get(i).copied().unwrap_or(0.0);
            if l == 0.0 {
                continue;
            }
            let k = a.stage.get(i).copied().unwrap_or(0.0) as usize;
            add_gradient(s, a, i, k, l);
        }
    }
    backward_pass(s, dy, a, true, s.n);
    if to_x0s {
        forward_pass(s, dy, a.gain, a.ff, x0, a.x0s, a.u0, true, n);
        a.u0.iter().all(|v| v.is_finite())
    } else {
        forward_pass(s, dy, a.gain, a.ff, x0, a.rx, u, true, n);
        u.iter().all(|v| v.is_finite())
    }
}

/// `lx_k, lu_k += weight · J_i` for active constraint `i` at stage `k`.
#[inline(always)]
fn add_gradient(s: Shape, a: &mut WarmAreas<'_>, i: usize, k: usize, weight: f64) {
    let (nx, nu, nw) = (s.nx, s.nu, s.nx + s.nu);
    let Some(g) = a.grad.get(i * nw..(i + 1) * nw) else {
        return;
    };
    let (gx, gu) = g.split_at(nx.min(g.len()));
    if let Some(lx) = a.lx.get_mut(k * nx..(k + 1) * nx) {
        for (l, g) in lx.iter_mut().zip(gx) {
            *l += weight * g;
        }
    }
    if k < s.n
        && let Some(lu) = a.lu.get_mut(k * nu..(k + 1) * nu)
    {
        for (l, g) in lu.iter_mut().zip(gu) {
            *l += weight * g;
        }
    }
}

/// The multipliers of the `count` active constraints and the plan they
/// give, into `u` (which holds the linearization point `Ū` on entry), from
/// the unconstrained optimum `U₀` (in `u0`, `x0s`): the Gram matrix from one response
/// per constraint, its Cholesky, `λ = G⁻¹ r` with `r_a` the linearized
/// constraint's value at `U₀`, and the unconstrained solve with the
/// weighted gradients.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn solve_active<P: Stages>(
    prob: &P,
    s: Shape,
    dy: &Dynamics<'_>,
    a: &mut WarmAreas<'_>,
    x0: &[f64],
    u: &mut [f64],
    count: usize,
) -> bool {
    let (nx, nu, nw) = (s.nx, s.nu, s.nx + s.nu);
    a.lam.fill(0.0);
    if count == 0 {
        u.copy_from_slice(a.u0);
        return true;
    }
    // z_k(U) − z̄_k · J for constraint r, from states `xs` and inputs `us`.
    let linear = |a: &WarmAreas<'_>, r: usize, xs: &[f64], us: &[f64], base: Option<&[f64]>| {
        let kr = a.stage.get(r).copied().unwrap_or(0.0) as usize;
        let Some(g) = a.grad.get(r * nw..(r + 1) * nw) else {
            return f64::NAN;
        };
        let (gx, gu) = g.split_at(nx.min(g.len()));
        let x = xs.get(kr * nx..(kr + 1) * nx).unwrap_or(&[]);
        let mut v = match base {
            Some(xb) => {
                let xb = xb.get(kr * nx..(kr + 1) * nx).unwrap_or(&[]);
                gx.iter()
                    .zip(x)
                    .zip(xb)
                    .map(|((g, x), b)| g * (x - b))
                    .sum()
            }
            None => dot(gx, x),
        };
        if kr < s.n {
            v += dot(gu, us.get(kr * nu..(kr + 1) * nu).unwrap_or(&[]));
        }
        v
    };
    // The columns of G not current: constraints new to the set, and
    // curved ones, whose gradients moved with the point. G is symmetric, so
    // a column computed gives its row too.
    let last = (0..count)
        .map(|r| a.stage.get(r).copied().unwrap_or(0.0) as usize)
        .max()
        .unwrap_or(0);
    for b in 0..count {
        if a.fresh.get(b).is_some_and(|f| *f == 1.0) {
            continue;
        }
        // Response to constraint b: the homogeneous problem with its
        // gradient as the only linear term, up to the last active stage.
        a.lx.fill(0.0);
        a.lu.fill(0.0);
        let kb = a.stage.get(b).copied().unwrap_or(0.0) as usize;
        add_gradient(s, a, b, kb, 1.0);
        backward_pass(s, dy, a, false, kb);
        forward_pass(s, dy, a.gain, a.ff, &[], a.rx, a.ru, false, last);
        for r in 0..count {
            let v = -linear(a, r, a.rx, a.ru, None);
            set(a.gram, r * MAX_ACTIVE + b, v);
            set(a.gram, b * MAX_ACTIVE + r, v);
        }
        let linear_row = a.bent.get(b).is_some_and(|c| *c == 0.0);
        set(a.fresh, b, if linear_row { 1.0 } else { 0.0 });
    }
    // r_b = c_b(Ū) + J_b (z(U₀) − z̄): the input part against Ū's inputs.
    for b in 0..count {
        let kb = a.stage.get(b).copied().unwrap_or(0.0) as usize;
        let du = linear(a, b, a.x0s, a.u0, Some(a.xbar))
            - if kb < s.n {
                let g = a.grad.get(b * nw + nx..(b + 1) * nw).unwrap_or(&[]);
                dot(g, u.get(kb * nu..(kb + 1) * nu).unwrap_or(&[]))
            } else {
                0.0
            };
        let c = a.cbar.get(b).copied().unwrap_or(f64::NAN);
        set(a.lam, b, c + du);
    }
    for r in 0..count {
        for c in 0..count {
            let v = a.gram.get(r * MAX_ACTIVE + c).copied().unwrap_or(f64::NAN);
            set(a.gfac, r * count + c, v);
        }
    }
    let (Some(g), Some(lam)) = (a.gfac.get_mut(..count * count), a.lam.get_mut(..count)) else {
        return false;
    };
    if !cholesky_checked(g, count) {
        return false;
    }
    solve_checked(g, count, lam);
    if !lam.iter().all(|l| l.is_finite()) {
        return false;
    }
    unconstrained(prob, s, dy, a, x0, u, false, true)
}

/// [`cholesky`] for a size known only at run time, every index checked.
#[inline(always)]
fn cholesky_checked(m: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = m.get(j * n + j).copied().unwrap_or(f64::NAN);
        for k in 0..j {
            let l = m.get(j * n + k).copied().unwrap_or(f64::NAN);
            d -= l * l;
        }
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let inv = 1.0 / crate::dense::sqrt(d);
        if let Some(slot) = m.get_mut(j * n + j) {
            *slot = inv;
        }
        for i in j + 1..n {
            let mut x = m.get(i * n + j).copied().unwrap_or(f64::NAN);
            for k in 0..j {
                x -= m.get(i * n + k).copied().unwrap_or(f64::NAN)
                    * m.get(j * n + k).copied().unwrap_or(f64::NAN);
            }
            if let Some(slot) = m.get_mut(i * n + j) {
                *slot = x * inv;
            }
        }
    }
    true
}

/// [`cholesky_solve`] with every index checked.
#[inline(always)]
fn solve_checked(l: &[f64], n: usize, b: &mut [f64]) {
    let at = |i: usize, j: usize| l.get(i * n + j).copied().unwrap_or(f64::NAN);
    for i in 0..n {
        let mut v = b.get(i).copied().unwrap_or(f64::NAN);
        for k in 0..i {
            v -= at(i, k) * b.get(k).copied().unwrap_or(f64::NAN);
        }
        if let Some(slot) = b.get_mut(i) {
            *slot = v * at(i, i);
        }
    }
    for i in (0..n).rev() {
        let mut v = b.get(i).copied().unwrap_or(f64::NAN);
        for k in i + 1..n {
            v -= at(k, i) * b.get(k).copied().unwrap_or(f64::NAN);
        }
        if let Some(slot) = b.get_mut(i) {
            *slot = v * at(i, i);
        }
    }
}

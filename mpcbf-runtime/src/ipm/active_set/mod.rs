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
    Work, jac_row, pattern, total,
};
use crate::dense::{amax, dot};
use crate::layout::layout;

mod lq;
use lq::{factor, set, solve_active, unconstrained};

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

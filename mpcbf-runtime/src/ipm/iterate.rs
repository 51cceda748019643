//! The parts of one interior-point iteration that `solve_with` calls by
//! name: the rollout and constraint evaluation, the convergence test and
//! the reasons to stop short of it. Inlined, so the loop compiles as if
//! they were written in it.

use super::residuals::{eval_all, objective};
use super::*;

/// Rolls the inputs out from `x0` and evaluates every constraint there
/// (`first`: the constant Jacobian rows too); `false` on a failure.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn evaluate<P: Stages, const V: bool>(
    dy: &Dynamics<'_>,
    prob: &mut P,
    s: Shape,
    x0: &[f64],
    u: &[f64],
    w: &mut View<'_>,
    written: bool,
    first: bool,
) -> bool {
    rollout_with::<P::Kernels, V>(
        dy,
        s,
        x0,
        u,
        w.xs,
        pattern::masks(pattern::whole::<V>(s), w.mar, w.mac, w.mbr, w.mbc).as_ref(),
        written,
    );
    eval_all(prob, s, w.xs, u, w.c, w.jac, w.one, first)
}

/// The convergence test of one iterate: small residuals and a duality gap
/// small next to the objective; `None` on a numerical failure. The dual
/// residual, the gradient of the Lagrangian in the inputs, costs an
/// adjoint recursion and serves this test alone, so it is computed only
/// once the primal residual passes (and the objective only once both
/// residuals do).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn converged<P: Stages, const V: bool>(
    dy: &Dynamics<'_>,
    prob: &P,
    s: Shape,
    w: &mut View<'_>,
    u: &[f64],
    settings: &Settings,
    mu: f64,
    pres: f64,
    gscale: f64,
    rows: usize,
    written: bool,
) -> Option<bool> {
    if pres > settings.tol * (1.0 + amax(w.c)) {
        return Some(false);
    }
    if !riccati::backward::<P::Kernels, V>(
        dy,
        s,
        riccati::Gradients::of_lagrangian(w, pattern::whole::<V>(s)),
        written,
    ) {
        return None;
    }
    let dres = amax(w.rd);
    if !dres.is_finite() {
        return None;
    }
    Some(
        dres <= settings.tol * gscale
            && rows as f64 * mu <= settings.gap_tol * (1.0 + objective(prob, s, w.xs, u).abs()),
    )
}

/// Why the iteration stops short of convergence, if it does: duals that
/// explode mean the constraints cannot all hold (at an optimum they
/// balance the cost's gradient, so a million times its scale is far beyond
/// any feasible problem's, and stopping there spares unreachable sets most
/// of their iterations; a false stop only costs a plan, verification
/// decides). A primal residual that no longer falls is the mark of a
/// problem with no feasible point; there the duals are checked for a proof
/// of it (`farkas`), which they give many iterations before they explode.
/// Solves that make progress never pay for the check.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn stop_reason<P: Stages, const V: bool>(
    dy: &Dynamics<'_>,
    prob: &P,
    s: Shape,
    w: &mut View<'_>,
    u: &[f64],
    lo: &[f64],
    hi: &[f64],
    gscale: f64,
    pres: f64,
    last_pres: f64,
    written: bool,
) -> Option<Termination> {
    let dual_cap = 1e6 * gscale;
    if amax(w.z) > dual_cap || amax(w.zb) > dual_cap {
        return Some(Termination::DualsDiverged);
    }
    let stalled = pres > STALL * last_pres;
    (stalled && farkas::certifies_infeasible::<P, V>(dy, prob, s, w, u, lo, hi, written))
        .then_some(Termination::ProvedInfeasible)
}

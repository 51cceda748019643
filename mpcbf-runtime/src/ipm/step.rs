//! One iteration's moves: where a solve starts (interior inputs, slacks and
//! duals, cold or warm), its primal residuals, Mehrotra's predictor-corrector
//! direction over the factored Newton system, and how far along it the
//! iterate goes (the step lengths and the fraction-to-the-boundary rule).

use super::riccati::direction;
use super::work_areas::View;
use super::{Duals, Dynamics, Shape, Stages, WARM_FLOOR};

/// The step lengths of one iteration: `primal` for the inputs and every
/// slack, `dual` for every dual. They are equal unless the solve takes
/// separate steps (a cold start, see [`predictor_corrector`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct Steps {
    pub(super) primal: f64,
    pub(super) dual: f64,
}

impl Steps {
    /// The smaller of the two, for both: the one step of a joint rule.
    #[inline(always)]
    pub(super) fn joint(self) -> Steps {
        let a = self.primal.min(self.dual);
        Steps { primal: a, dual: a }
    }

    /// The smaller primal and the smaller dual step of two bounds on them.
    #[inline(always)]
    pub(super) fn min(self, other: Steps) -> Steps {
        Steps {
            primal: self.primal.min(other.primal),
            dual: self.dual.min(other.dual),
        }
    }
}

/// The largest steps in `(0, cap]` keeping `s + α_p ds ≥ 0` (the primal
/// step `α_p`) and `z + α_d dz ≥ 0` (the dual step `α_d`), in one pass
/// over both pairs.
#[inline(always)]
fn max_steps(s: &[f64], ds: &[f64], z: &[f64], dz: &[f64], cap: f64) -> Steps {
    let (mut primal, mut dual) = (cap, cap);
    for (((s, ds), z), dz) in s.iter().zip(ds).zip(z).zip(dz) {
        if *ds < 0.0 {
            let t = -s / ds;
            if t < primal {
                primal = t;
            }
        }
        if *dz < 0.0 {
            let t = -z / dz;
            if t < dual {
                dual = t;
            }
        }
    }
    Steps { primal, dual }
}

/// `(s + α_p ds)·(z + α_d dz)`: the complementarity after the steps.
#[inline(always)]
fn gap_after(s: &[f64], ds: &[f64], z: &[f64], dz: &[f64], step: Steps) -> f64 {
    let mut acc = 0.0;
    for (((s, ds), z), dz) in s.iter().zip(ds).zip(z).zip(dz) {
        acc += (s + step.primal * ds) * (z + step.dual * dz);
    }
    acc
}

/// Moves the starting inputs strictly inside their bounds (NaN and
/// infinite ones to the middle), as an interior point needs.
#[inline(always)]
pub(super) fn interior_inputs(u: &mut [f64], lo: &[f64], hi: &[f64]) {
    for ((u, lo), hi) in u.iter_mut().zip(lo).zip(hi) {
        let width = hi - lo;
        *u = if u.is_finite() {
            u.max(lo + 1e-3 * width).min(hi - 1e-3 * width)
        } else {
            0.5 * (lo + hi)
        };
    }
}

/// Slacks that make the general constraints feasible at the start, and
/// duals at one, or both from `start` (floored at [`WARM_FLOOR`]) when its
/// lengths fit; the bound slacks are the inputs' distances to their bounds.
/// Whether `start` was used (a warm start).
#[inline(always)]
pub(super) fn start_slacks_and_duals(
    w: &mut View<'_>,
    start: Option<Duals<'_>>,
    u: &[f64],
    lo: &[f64],
    hi: &[f64],
) -> bool {
    let (p, nb) = (w.sl.len(), w.zb.len());
    let warm = match start {
        Some(d) if d.s.len() == p && d.z.len() == p && d.zb.len() == nb => {
            // Keep the slack at least as large as the constraint's room, so
            // a start that became infeasible is not made worse.
            let floor = |v: f64| {
                if v.is_finite() {
                    v.max(WARM_FLOOR)
                } else {
                    1.0
                }
            };
            for ((((sl, z), c), s0), z0) in
                w.sl.iter_mut()
                    .zip(w.z.iter_mut())
                    .zip(w.c.iter())
                    .zip(d.s)
                    .zip(d.z)
            {
                *sl = floor(*s0).max(if c.is_finite() { -c } else { 1.0 });
                *z = floor(*z0);
            }
            for (zb, z0) in w.zb.iter_mut().zip(d.zb) {
                *zb = floor(*z0);
            }
            true
        }
        _ => {
            for ((sl, z), c) in w.sl.iter_mut().zip(w.z.iter_mut()).zip(w.c.iter()) {
                *sl = if c.is_finite() { (-c).max(1e-2) } else { 1.0 };
                *z = 1.0;
            }
            w.zb.fill(1.0);
            false
        }
    };
    let nv = u.len();
    let (sl, sh) = w.sb.split_at_mut(nv.min(nb));
    for ((((sl, sh), u), lo), hi) in sl.iter_mut().zip(sh).zip(u.iter()).zip(lo).zip(hi) {
        *sl = u - lo;
        *sh = hi - u;
    }
    warm
}

/// The primal residuals: `c + s` for the general constraints, and for the
/// bounds `lo − u + s` and `u − hi + s`.
#[inline(always)]
pub(super) fn primal_residuals(w: &mut View<'_>, u: &[f64], lo: &[f64], hi: &[f64]) {
    for ((rp, c), sl) in w.rp.iter_mut().zip(w.c.iter()).zip(w.sl.iter()) {
        *rp = c + sl;
    }
    let (nv, nb) = (u.len(), w.rpb.len());
    let (rl, rh) = w.rpb.split_at_mut(nv.min(nb));
    let (sl, sh) = w.sb.split_at(nv.min(nb));
    for (((((rl, rh), sl), sh), u), (lo, hi)) in rl
        .iter_mut()
        .zip(rh)
        .zip(sl)
        .zip(sh)
        .zip(u.iter())
        .zip(lo.iter().zip(hi))
    {
        *rl = lo - u + sl;
        *rh = u - hi + sh;
    }
}

/// Mehrotra's predictor-corrector with the factored Newton system: the
/// affine direction, the centering `σ = (μ_aff/μ)³`, the corrected
/// direction into `du`, `ds`, `dz`, `dsb`, `dzb`, and the step lengths that
/// keep a fraction of the distance to the boundary ([`boundary_fraction`]).
/// `None` if a direction failed.
///
/// With `split` the primal and the dual steps are each as long as their own
/// boundary allows, as interior-point codes for linear programs do (Wright,
/// *Primal-Dual Interior-Point Methods*, 1997, on step lengths in
/// practice); without it both take the shorter one. The solve splits them
/// only from a cold start ([`solve_with`]). There the bound duals start at
/// 1 beside inputs `10⁻³` of the box from the bound (a saturated local
/// law), so the inputs' first Newton step away from the bound sends those
/// duals below zero within a thousandth of a step, and a joint step stalls
/// at that length for two to four iterations while the inputs barely move.
/// Split, the inputs take their step and the duals theirs. From a warm
/// start the duals are an optimum's and the joint step converged in fewer
/// iterations: split there too, linear2d's first scenario took 3.5 % more
/// (commit 21e67fa).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn predictor_corrector<P: Stages, const V: bool>(
    dy: &Dynamics<'_>,
    prob: &P,
    s: Shape,
    w: &mut View<'_>,
    p: usize,
    mu: f64,
    split: bool,
    written: bool,
) -> Option<Steps> {
    // The longest steps within the boundary, split or joint.
    let within = |w: &View<'_>, cap: f64| {
        let both =
            max_steps(w.sl, w.ds, w.z, w.dz, cap).min(max_steps(w.sb, w.dsb, w.zb, w.dzb, cap));
        if split { both } else { both.joint() }
    };
    let nb = w.zb.len();
    // Predictor: rc = s∘z.
    for ((rc, sl), z) in w.rc.iter_mut().zip(w.sl.iter()).zip(w.z.iter()) {
        *rc = sl * z;
    }
    for ((rc, sb), zb) in w.rcb.iter_mut().zip(w.sb.iter()).zip(w.zb.iter()) {
        *rc = sb * zb;
    }
    if !direction::<P, V>(dy, prob, s, w, p, written) {
        return None;
    }
    let alpha = within(w, 1.0);
    let mu_aff = (gap_after(w.sl, w.ds, w.z, w.dz, alpha)
        + gap_after(w.sb, w.dsb, w.zb, w.dzb, alpha))
        / (p + nb) as f64;
    let ratio = (mu_aff / mu).clamp(0.0, 1.0);
    let sigma = ratio * ratio * ratio;

    // Corrector: rc = s∘z + Δs_aff∘Δz_aff − σμ.
    w.dsa.copy_from_slice(w.ds);
    w.dza.copy_from_slice(w.dz);
    w.dsba.copy_from_slice(w.dsb);
    for ((((rc, sl), z), dsa), dza) in
        w.rc.iter_mut()
            .zip(w.sl.iter())
            .zip(w.z.iter())
            .zip(w.dsa.iter())
            .zip(w.dza.iter())
    {
        *rc = sl * z + dsa * dza - sigma * mu;
    }
    // dzb still holds the affine direction here.
    for ((((rc, sb), zb), dsba), dzb) in w
        .rcb
        .iter_mut()
        .zip(w.sb.iter())
        .zip(w.zb.iter())
        .zip(w.dsba.iter())
        .zip(w.dzb.iter())
    {
        *rc = sb * zb + dsba * dzb - sigma * mu;
    }
    if !direction::<P, V>(dy, prob, s, w, p, written) {
        return None;
    }
    let tau = boundary_fraction(mu);
    let reach = within(w, 1.0 / tau);
    Some(Steps {
        primal: (tau * reach.primal).min(1.0),
        dual: (tau * reach.dual).min(1.0),
    })
}

/// The fraction of the way to the boundary a step may go: IPOPT's rule
/// `τ = max(0.99, 1 − μ)` (the fraction-to-the-boundary rule of
/// Wächter and Biegler, 2006), kept below
/// `1 − 10⁻⁸` so that a slack or dual never lands on zero.
///
/// A fixed `τ = 0.99` cuts even a feasible full Newton step to 0.99 of
/// itself, so every residual falls by exactly 100× per iteration however
/// good the step: near the optimum that is one or two iterations more per
/// solve. Letting `τ → 1` as `μ → 0` keeps the iterates away from the
/// boundary early and takes the Newton step whole at the end (9 % fewer
/// iterations over every spec's scenarios, commit a1dbeb7).
#[inline(always)]
pub(super) fn boundary_fraction(mu: f64) -> f64 {
    (1.0 - mu).clamp(0.99, 1.0 - 1e-8)
}

/// Moves the iterate along the direction, the inputs and slacks by the
/// primal step and the duals by the dual one, keeping slacks and duals
/// strictly positive.
#[inline(always)]
pub(super) fn take_step(w: &mut View<'_>, u: &mut [f64], step: Steps) {
    let Steps { primal, dual } = step;
    for (u, du) in u.iter_mut().zip(w.du.iter()) {
        *u += primal * du;
    }
    for (((sl, z), ds), dz) in
        w.sl.iter_mut()
            .zip(w.z.iter_mut())
            .zip(w.ds.iter())
            .zip(w.dz.iter())
    {
        *sl = (*sl + primal * ds).max(1e-300);
        *z = (*z + dual * dz).max(1e-300);
    }
    for (((sb, zb), dsb), dzb) in
        w.sb.iter_mut()
            .zip(w.zb.iter_mut())
            .zip(w.dsb.iter())
            .zip(w.dzb.iter())
    {
        *sb = (*sb + primal * dsb).max(1e-300);
        *zb = (*zb + dual * dzb).max(1e-300);
    }
}

/// `is = 1/s`, `zs = z/s`, `iz = 1/z`, entry by entry.
#[inline(always)]
pub(super) fn reciprocals(s: &[f64], z: &[f64], is: &mut [f64], zs: &mut [f64], iz: &mut [f64]) {
    for ((((s, z), is), zs), iz) in s
        .iter()
        .zip(z)
        .zip(is.iter_mut())
        .zip(zs.iter_mut())
        .zip(iz.iter_mut())
    {
        *is = 1.0 / s;
        *zs = z * *is;
        *iz = 1.0 / z;
    }
}

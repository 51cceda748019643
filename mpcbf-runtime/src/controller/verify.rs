//! The check every plan passes before its first input is applied: a
//! rollout on the exact model, with every input bound, input row and
//! safe-set constraint at every predicted state, the terminal set, and
//! finiteness.
//!
//! A plan the solver made must pass with [`PLAN_MARGIN`] to spare; a plan
//! built from one already verified (Theorem 1's shift) or from a certified
//! set's law passes with none. The shift's identities hold with equality in
//! exact arithmetic (a saturated input corrected by a drift at a vertex of
//! `W` lands exactly on its tightened bound), so in f64 it loses a few ulps
//! per step; the margin a fresh plan keeps pays for them, and the shift never
//! fails by rounding.
use super::Step;
use crate::dense::dot;
use crate::model::Model;
use crate::subproblem::NO_SET;

/// What a plan the solver made keeps to spare in every check: `τ = 10⁻¹²`.
/// Inputs keep `τ (1 + |bound|)` from each (tightened) bound and rows
/// `τ (1 + |w|)` from their right side; safe-set values and `h_j`, which is
/// dimensionless, keep `τ`. A shift loses a few ulps of the magnitudes
/// involved per stage; `τ` is about 4,500 ulps of a value of order one,
/// which is the assumption docs/robust.md states. It is far below the
/// subproblem's own margins (`safe_margin`, `terminal_margin`), but the
/// interior point meets those only to its tolerance: at 10⁻⁹ the double
/// integrator's filter refused plans whose `g` or `h` lay between 0 and
/// 10⁻⁹ and took other paths (tests/tests/routing.rs).
pub const PLAN_MARGIN: f64 = 1e-12;

/// The margin of plans built from a verified plan or a certified law.
pub(super) const INHERITED: f64 = 0.0;

/// `[lo, hi]` with `margin` kept from both ends, as [`Step::verify`] checks
/// it; the solver's plans are clamped into exactly this box. An infinite
/// bound keeps nothing (`0 · ∞` would be NaN).
#[inline(always)]
pub(super) fn inner(lo: f64, hi: f64, margin: f64) -> (f64, f64) {
    (lo + keep(lo, margin), hi - keep(hi, margin))
}

/// `margin · (1 + |bound|)`, and 0 for an infinite bound or no margin.
#[inline(always)]
fn keep(bound: f64, margin: f64) -> f64 {
    if margin == 0.0 || !bound.is_finite() {
        0.0
    } else {
        margin * (1.0 + bound.abs())
    }
}

impl<M: Model> Step<'_, '_, M> {
    /// Rolls `u` out from `x` on the exact model into `cand_x` and checks
    /// every condition with `margin` to spare ([`PLAN_MARGIN`] or
    /// [`INHERITED`]): inputs inside their bounds, `g_i ≥ 0` at x_1..x_N,
    /// `h_j(x_N) ≥ 0` (unless `j` is [`NO_SET`]), all finite. With a tube, every constraint is the tightened one of
    /// its stage: inputs in `[lo + T_k, hi − T_k]` (the stored bounds),
    /// rows `G u + T_k ≤ w`, and `g_i(x) − Σ_l ē_{k,l} |∂_l g_i(x)| − κ_k ≥ 0`
    /// with the gradient at the predicted state itself.
    #[inline(always)]
    pub(super) fn verify(&mut self, x: &[f64], j: usize, margin: f64) -> bool {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let (rows, rhs) = (self.model.rows(), self.model.rows_rhs());
        let tube = if self.st.robust {
            self.model.tube()
        } else {
            None
        };
        self.ws.cand_x[..nx].copy_from_slice(&x[..nx]);
        for k in 0..n {
            let uk = &self.ws.u[k * nu..(k + 1) * nu];
            // Stage k's bounds: the model's, tightened with a tube.
            let lo = &self.ws.lo[k * nu..(k + 1) * nu];
            let hi = &self.ws.hi[k * nu..(k + 1) * nu];
            for i in 0..nu {
                let (lo, hi) = inner(lo[i], hi[i], margin);
                if !(uk[i] >= lo && uk[i] <= hi) {
                    return false;
                }
            }
            for r in 0..d.n_rows {
                let tight = tube.map_or(0.0, |t| {
                    t.rows.get(k * d.n_rows + r).copied().unwrap_or(f64::NAN)
                });
                let keep = keep(rhs[r], margin);
                if !(dot(&rows[r * nu..(r + 1) * nu], uk) + tight + keep <= rhs[r]) {
                    return false;
                }
            }
            let (head, tail) = self.ws.cand_x.split_at_mut((k + 1) * nx);
            self.model.step(&head[k * nx..], uk, &mut tail[..nx]);
            let xk = &tail[..nx];
            if !xk.iter().all(|v| v.is_finite()) {
                return false;
            }
            self.model.safe_values(xk, self.ws.g);
            if !self.ws.g.iter().all(|g| *g >= margin) {
                return false;
            }
            if let Some(t) = tube {
                let ns = d.n_safe;
                let (Some(e), Some(kappa)) = (
                    t.state.get((k + 1) * nx..(k + 2) * nx),
                    t.safe.get((k + 1) * ns..(k + 2) * ns),
                ) else {
                    return false;
                };
                for (i, kappa) in kappa.iter().enumerate() {
                    self.model.safe_gradient(i, xk, self.ws.v3);
                    let mut v = self.ws.g[i] - kappa;
                    for (e, g) in e.iter().zip(self.ws.v3.iter()) {
                        v -= e * g.abs();
                    }
                    if !(v >= margin) {
                        return false;
                    }
                }
            }
        }
        j == NO_SET || self.model.h(j, &self.ws.cand_x[n * nx..(n + 1) * nx]) >= margin
    }
}

//! The check every plan passes before its first input is applied: a
//! rollout on the exact model, with every input bound, input row and
//! safe-set constraint at every predicted state, the terminal set, and
//! finiteness.
use super::Step;
use crate::dense::dot;
use crate::model::Model;
use crate::stages::NO_SET;

impl<M: Model> Step<'_, '_, M> {
    /// Rolls `u` out from `x` on the exact model into `cand_x` and checks
    /// every condition; the margins are zero: inputs inside their bounds,
    /// `g_i ≥ 0` at x_1..x_N, `h_j(x_N) ≥ 0` (unless `j` is [`NO_SET`]),
    /// all finite.
    #[inline(always)]
    pub(super) fn verify(&mut self, x: &[f64], j: usize) -> bool {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let (lo, hi) = (self.model.u_lower(), self.model.u_upper());
        let (rows, rhs) = (self.model.rows(), self.model.rows_rhs());
        self.ws.cand_x[..nx].copy_from_slice(&x[..nx]);
        for k in 0..n {
            let uk = &self.ws.u[k * nu..(k + 1) * nu];
            for i in 0..nu {
                if !(uk[i] >= lo[i] && uk[i] <= hi[i]) {
                    return false;
                }
            }
            for r in 0..d.n_rows {
                if !(dot(&rows[r * nu..(r + 1) * nu], uk) <= rhs[r]) {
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
            if !self.ws.g.iter().all(|g| *g >= 0.0) {
                return false;
            }
        }
        j == NO_SET || self.model.h(j, &self.ws.cand_x[n * nx..(n + 1) * nx]) >= 0.0
    }
}

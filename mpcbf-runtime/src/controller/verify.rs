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
    /// all finite. With a tube, every constraint is the tightened one of
    /// its stage: inputs in `[lo + T_k, hi − T_k]` (the stored bounds),
    /// rows `G u + T_k ≤ w`, and `g_i(x) − Σ_l ē_{k,l} |∂_l g_i(x)| − κ_k ≥ 0`
    /// with the gradient at the predicted state itself.
    #[inline(always)]
    pub(super) fn verify(&mut self, x: &[f64], j: usize) -> bool {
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
                if !(uk[i] >= lo[i] && uk[i] <= hi[i]) {
                    return false;
                }
            }
            for r in 0..d.n_rows {
                let tight = tube.map_or(0.0, |t| {
                    t.rows.get(k * d.n_rows + r).copied().unwrap_or(f64::NAN)
                });
                if !(dot(&rows[r * nu..(r + 1) * nu], uk) + tight <= rhs[r]) {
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
                    if !(v >= 0.0) {
                        return false;
                    }
                }
            }
        }
        j == NO_SET || self.model.h(j, &self.ws.cand_x[n * nx..(n + 1) * nx]) >= 0.0
    }
}

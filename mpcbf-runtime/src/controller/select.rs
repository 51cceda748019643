//! Which terminal sets a step tries, and in which order: the plan's own set
//! first, and sets skipped by two sound tests (one that no input sequence
//! can reach, and one whose cost floor cannot beat the best plan found).
use super::{Step, trace};
use crate::dense::{dot, matvec};
use crate::model::Model;

impl<M: Model> Step<'_, '_, M> {
    /// Sets are tried with the last chosen set first.
    #[inline(always)]
    pub(super) fn set_by_rank(&mut self, rank: usize) -> usize {
        let d = self.model.dims();
        if self.st.has_plan && self.st.plan_set < d.n_sets {
            if rank == 0 {
                return self.st.plan_set;
            }
            let mut r = rank - 1;
            for j in 0..d.n_sets {
                if j == self.st.plan_set {
                    continue;
                }
                if r == 0 {
                    return j;
                }
                r -= 1;
            }
        }
        rank
    }

    /// A necessary condition for reaching `C_j` at step N: with the free
    /// response `e_N`, `w = x̄ − e_N` and `v = P w`, some admissible input
    /// sequence must push `vᵀx_N` up to `min_{x ∈ C_j} vᵀx = vᵀx̄ − √(wᵀPw)`.
    /// The largest `vᵀ F_N U` over the input box is its support function.
    /// Sets that fail it are skipped; the test ignores the safe set, so it
    /// never skips a reachable set. It holds for linear dynamics only, so
    /// a nonlinear model tries every set.
    #[inline(always)]
    pub(super) fn reachable(&mut self, j: usize) -> bool {
        let d = self.model.dims();
        if d.nonlinear {
            return true;
        }
        let nx = d.nx;
        let nu_t = d.horizon * d.nu;
        let set = self.model.terminal(j);
        for i in 0..nx {
            self.ws.v1[i] = set.center[i] - self.ws.e_n[i];
        }
        matvec(set.p, nx, nx, self.ws.v1, self.ws.v2);
        let wpw = dot(self.ws.v1, self.ws.v2);
        if wpw <= 1.0 {
            return true;
        }
        // vᵀ(x̄ − e_N) − √(wᵀPw) = wᵀPw − √(wᵀPw) is what the inputs must supply.
        let need = wpw - crate::dense::sqrt(wpw);
        let mut supply = 0.0;
        for col in 0..nu_t {
            let mut a = 0.0;
            for i in 0..nx {
                a += self.ws.v2[i] * self.ws.f_n[i * nu_t + col];
            }
            supply += if a > 0.0 {
                a * self.ws.hi[col]
            } else {
                a * self.ws.lo[col]
            };
        }
        supply >= need * (1.0 - 1e-9)
    }

    /// A lower bound on the eq. 9 cost of any plan ending in `C_j`: its
    /// terminal term. For `x ∈ C_j`, `‖goal − x̄‖_P ≤ √λ_max(P)‖goal − x‖ + 1`
    /// and `λ_max(P) ≤ tr P`, so `‖goal − x‖ ≥ (‖goal − x̄‖_P − 1)/√tr P`;
    /// the terminal weight is bounded below by its Gershgorin bound. No
    /// eigenvalue solver is needed on the target.
    #[inline(always)]
    pub(super) fn cost_floor(&mut self, j: usize) -> f64 {
        let nx = self.model.dims().nx;
        let set = self.model.terminal(j);
        let cost = self.model.cost();
        for i in 0..nx {
            self.ws.v1[i] = cost.goal[i] - set.center[i];
        }
        matvec(set.p, nx, nx, self.ws.v1, self.ws.v2);
        let dist_p = crate::dense::sqrt(dot(self.ws.v1, self.ws.v2).max(0.0));
        if dist_p <= 1.0 {
            return 0.0;
        }
        let dist = (dist_p - 1.0) / crate::dense::sqrt(trace(set.p, nx));
        let mut lam = f64::INFINITY;
        for i in 0..nx {
            let mut off = 0.0;
            for k in 0..nx {
                if k != i {
                    let v = cost.p[i * nx + k];
                    off += if v < 0.0 { -v } else { v };
                }
            }
            lam = lam.min(cost.p[i * nx + i] - off);
        }
        if lam > 0.0 { lam * dist * dist } else { 0.0 }
    }
}

//! Which terminal sets a step tries, and in which order: the plan's own set
//! first; on a route of the island graph the sets on the way before the
//! others; and sets skipped by two sound tests (one that no input sequence
//! can reach, and one whose cost floor cannot beat the best plan found).
use super::{Mode, Step, trace};
use crate::dense::{dot, matvec};
use crate::model::Model;

/// Separating directions the reachability test tries per set and step.
pub const REACH_ROUNDS: usize = 32;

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

    /// Whether this step follows the island graph: controller mode, routing
    /// on, and a plan whose island has a route to the goal's. From an
    /// island without one every set is tried, as without routes.
    ///
    /// In filter mode, and in controller mode with a reference (which has
    /// no route to follow), a step is routed when the graph has edges from
    /// the plan's island: it tries that island and its neighbours first.
    #[inline(always)]
    pub(super) fn routed(&self, mode: Mode) -> bool {
        if !(self.st.lab.switches().route && self.st.has_plan) {
            return false;
        }
        let Some(r) = self.routes() else {
            return false;
        };
        match mode {
            Mode::Control if self.st.reference => {
                neighbors(r, self.st.plan_set).is_some_and(|n| !n.is_empty())
            }
            Mode::Control => r
                .next
                .get(self.st.plan_set)
                .is_some_and(|&n| n < self.model.dims().n_sets),
            Mode::Filter => neighbors(r, self.st.plan_set).is_some_and(|n| !n.is_empty()),
        }
    }

    /// Whether set `j` is on this step's way: in controller mode the plan's
    /// island, the next one on its route, or the goal's; in filter mode
    /// and with a reference the plan's island or a neighbour of it in the
    /// graph.
    #[inline(always)]
    pub(super) fn on_route(&self, mode: Mode, j: usize) -> bool {
        let Some(r) = self.routes() else {
            return true;
        };
        if j == self.st.plan_set {
            return true;
        }
        match mode {
            Mode::Control if !self.st.reference => Some(j) == self.st.waypoint || j == r.goal,
            _ => neighbors(r, self.st.plan_set).is_some_and(|n| n.contains(&j)),
        }
    }

    /// Whether a verified plan ending in `C_j` at cost `obj` replaces the
    /// best one so far, `(k, best)`.
    ///
    /// A controller with routes puts progress first: the plan into the
    /// island fewer route hops from the goal's wins (islands without a
    /// route count as farthest), and among equal hops the cheaper. Its
    /// stage costs track the route's next island, a rest state, so a plan
    /// that stays behind is often cheaper than one that reaches on, and
    /// taking the cheaper slowed the state at every waypoint and kept it on
    /// the graph's coarse detours: the maze's `through_the_maze` cost 8912
    /// against 6667 now, a point mass with drag 28 % over the unrouted
    /// controller against 0.5 % now. In filter mode or without routes the
    /// cheaper plan wins.
    ///
    /// Progress first also settles most near-ties: overlapping sets whose
    /// plans cost the same to 10 or 12 digits, where rounding picked the
    /// set (linear2d's first step chose `lower` or `origin` by its last
    /// digits). Among equal hops, a cost counts as lower only by more than
    /// twice the solver's accuracy on objectives (`gap_tol` of
    /// `1 + |cost|`): below that the two are the same to the solver, and
    /// the incumbent, tried first (the plan's set), stays. Without it a
    /// plan solved to the exact optimum (the warm step's) and one solved
    /// to the interior point's tolerance chose sets by noise.
    #[inline(always)]
    pub(super) fn beats(
        &self,
        mode: Mode,
        (j, obj): (usize, f64),
        (k, best): (usize, f64),
    ) -> bool {
        let routes = match self.routes() {
            Some(r)
                if mode == Mode::Control && self.st.lab.switches().route && !self.st.reference =>
            {
                r
            }
            _ => return self.cheaper(obj, best),
        };
        let (hj, hk) = (hops(routes, j), hops(routes, k));
        if hj != hk {
            return hj < hk;
        }
        self.cheaper(obj, best)
    }

    /// Whether `obj` is below `best` by more than the solver's accuracy
    /// on objectives (see [`Step::beats`]).
    #[inline(always)]
    fn cheaper(&self, obj: f64, best: f64) -> bool {
        let scale = 1.0 + if best < 0.0 { -best } else { best };
        obj < best - 2.0 * self.settings.solver.gap_tol * scale
    }

    /// A necessary condition for reaching `C_j` at step N, by a separating
    /// hyperplane. The states reachable at N form `R = {F_N U + e_N : U in
    /// the input box}`; if some direction `c` has `max_{z ∈ R} cᵀz <
    /// min_{y ∈ C_j} cᵀy`, no plan ends in `C_j` and the set is skipped.
    /// Directions are `c = P p`, for which the ellipsoid's side needs no
    /// inverse: `min cᵀy = cᵀx̄ − √(pᵀPp)`, at `y = x̄ − p/√(pᵀPp)`; the
    /// reachable side is the support function of the box through `F_N`.
    ///
    /// `p` starts at `x̄ − e_N` and then takes Frank–Wolfe steps toward the
    /// point of `C_j − R` nearest the origin in the `P` metric: the sets
    /// are disjoint exactly when that point is not 0, and then `P p` along
    /// it separates them. At most [`REACH_ROUNDS`] directions are tried, a
    /// few hundred flops each; every one that fails to separate only means
    /// the set is solved. The test ignores the safe set and the terminal
    /// margin (both only shrink what is reachable), so it never skips a
    /// set a verified plan could end in. It holds for linear dynamics only,
    /// so a nonlinear model tries every set.
    #[inline(always)]
    pub(super) fn reachable(&mut self, j: usize) -> bool {
        let d = self.model.dims();
        if d.nonlinear {
            return true;
        }
        let nx = d.nx;
        let set = self.model.terminal(j);
        // e_N inside C_j: the sets meet as far as this test can tell (U = 0
        // may lie outside the box, but letting a set through only means
        // solving it).
        for i in 0..nx {
            self.ws.v1[i] = set.center[i] - self.ws.e_n[i];
        }
        matvec(set.p, nx, nx, self.ws.v1, self.ws.v2);
        if dot(self.ws.v1, self.ws.v2) <= 1.0 {
            return true;
        }
        // The direction that proved the set out of reach last step, if
        // any: the state moves little in one step, so it usually still does.
        if let Some(sep) = self.ws.sep.get(j * nx..(j + 1) * nx)
            && sep.iter().any(|v| *v != 0.0)
        {
            self.ws.v1.copy_from_slice(sep);
        }
        let out = self.separate(j);
        if let Some(sep) = self.ws.sep.get_mut(j * nx..(j + 1) * nx) {
            if out {
                sep.fill(0.0);
            } else {
                sep.copy_from_slice(self.ws.v1);
            }
        }
        out
    }

    /// After a solve of `C_j` that found no plan: if the direction from its
    /// last iterate's terminal state to the set's center, `p = x̄ − x_N`,
    /// separates the reachable set from `C_j`, it is kept in `sep`, where
    /// the next step's test starts. An infeasible solve's iterate heads
    /// for the point nearest the set, so `p` often separates where the
    /// test's own rounds did not reach one; the set is then skipped on the
    /// following steps (it stays sound: `sep` is only a starting direction,
    /// and a skip needs the test's proof).
    #[inline(always)]
    pub(super) fn learn_separation(&mut self, j: usize) {
        let d = self.model.dims();
        if d.nonlinear || !self.st.lab.switches().skip_unreachable {
            return;
        }
        let (nx, nxi) = (d.nx, crate::subproblem::xi_len(d));
        let at = d.horizon * nxi;
        let set = self.model.terminal(j);
        let Some(xn) = self.work.states().get(at..at + nx) else {
            return;
        };
        for i in 0..nx {
            self.ws.v1[i] = set.center[i] - xn[i];
        }
        if self.direction_separates(j)
            && let Some(sep) = self.ws.sep.get_mut(j * nx..(j + 1) * nx)
        {
            sep.copy_from_slice(self.ws.v1);
        }
    }

    /// Whether the direction `c = P p` (`p` in `v1`) separates the states
    /// reachable at step N from `C_j`, with the margin of [`Step::separate`].
    #[inline(always)]
    fn direction_separates(&mut self, j: usize) -> bool {
        let nx = self.model.dims().nx;
        matvec(self.model.terminal(j).p, nx, nx, self.ws.v1, self.ws.v2);
        let ppp = dot(self.ws.v1, self.ws.v2);
        if !(ppp > 1e-18) {
            return false;
        }
        let (gap, scale) = self.separation_gap(j, crate::dense::sqrt(ppp));
        gap > 1e-9 * scale
    }

    /// Along `c = P p` (in `v2`, with `r = √(pᵀPp)`): how far the least
    /// value of `C_j` lies beyond the most the inputs can reach,
    /// `cᵀx̄ − r − (cᵀe_N + the box's support along F_Nᵀc)` (positive: `c`
    /// separates), with the sum of the terms' magnitudes, which bounds the
    /// rounding error of both sums (the box's terms can cancel when it
    /// excludes 0). The reachable point that attains the support is left in
    /// `v4`.
    #[inline(always)]
    fn separation_gap(&mut self, j: usize, r: f64) -> (f64, f64) {
        let d = self.model.dims();
        let nx = d.nx;
        let nu_t = d.horizon * d.nu;
        let set = self.model.terminal(j);
        let mut need = -r;
        let mut scale = r;
        for i in 0..nx {
            let t = self.ws.v2[i] * (set.center[i] - self.ws.e_n[i]);
            need += t;
            scale += t.abs();
            self.ws.v4[i] = self.ws.e_n[i];
        }
        let mut supply = 0.0;
        for col in 0..nu_t {
            let mut a = 0.0;
            for i in 0..nx {
                a += self.ws.v2[i] * self.ws.f_n[i * nu_t + col];
            }
            let u = if a > 0.0 {
                self.ws.hi[col]
            } else {
                self.ws.lo[col]
            };
            supply += a * u;
            scale += (a * u).abs();
            for i in 0..nx {
                self.ws.v4[i] += self.ws.f_n[i * nu_t + col] * u;
            }
        }
        (need - supply, scale)
    }

    /// The search of [`Step::reachable`] from the direction in `v1`: false
    /// when some direction proves `C_j` out of reach (it is left in `v1`).
    #[inline(always)]
    fn separate(&mut self, j: usize) -> bool {
        let nx = self.model.dims().nx;
        let set = self.model.terminal(j);
        // p (v1), c = P p (v2), the highest reachable point z (v4), the
        // Frank–Wolfe direction and then P times it (v3).
        for _ in 0..REACH_ROUNDS {
            matvec(set.p, nx, nx, self.ws.v1, self.ws.v2);
            let ppp = dot(self.ws.v1, self.ws.v2);
            // A direction that has shrunk to nothing: the sets touch, as
            // far as this test sees.
            if ppp <= 1e-18 {
                return true;
            }
            let r = crate::dense::sqrt(ppp);
            // Separated, with a margin for rounding far above it.
            let (gap, scale) = self.separation_gap(j, r);
            if gap > 1e-9 * scale {
                return false;
            }
            // The Frank–Wolfe step on ‖p‖²_P over C_j − R: toward the
            // support point s = (x̄ − p/r) − z, by the exact line search
            // γ = −pᵀP(s − p) / (s − p)ᵀP(s − p), within [0, 1].
            for i in 0..nx {
                self.ws.v3[i] = set.center[i] - self.ws.v1[i] / r - self.ws.v4[i] - self.ws.v1[i];
            }
            let num = -dot(self.ws.v2, self.ws.v3);
            matvec(set.p, nx, nx, self.ws.v3, self.ws.v4);
            let den = dot(self.ws.v3, self.ws.v4);
            if !(num > 0.0 && den > 0.0) {
                return true;
            }
            let gamma = (num / den).min(1.0);
            for i in 0..nx {
                self.ws.v1[i] += gamma * self.ws.v3[i];
            }
        }
        true
    }

    /// A lower bound on the eq. 9 cost of any plan ending in `C_j`: its
    /// terminal term, about this step's target (the goal, or the next
    /// island's center on a route). For `x ∈ C_j`, `‖goal − x̄‖_P ≤ √λ_max(P)‖goal − x‖ + 1`
    /// and `λ_max(P) ≤ tr P`, so `‖goal − x‖ ≥ (‖goal − x̄‖_P − 1)/√tr P`;
    /// the terminal weight is bounded below by its Gershgorin bound. No
    /// eigenvalue solver is needed on the target.
    #[inline(always)]
    pub(super) fn cost_floor(&mut self, j: usize) -> f64 {
        let nx = self.model.dims().nx;
        let set = self.model.terminal(j);
        let cost = self.model.cost();
        for i in 0..nx {
            self.ws.v1[i] = self.ws.target[i] - set.center[i];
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

/// How many islands a route passes from `j` to the goal's (0 for the
/// goal's own), or `usize::MAX` without a route. Bounded by the number of
/// sets, so a malformed table cannot loop.
#[inline(always)]
fn hops(routes: crate::model::Routes<'_>, j: usize) -> usize {
    let mut at = j;
    for h in 0..=routes.next.len() {
        if at == routes.goal {
            return h;
        }
        match routes.next.get(at) {
            Some(&n) => at = n,
            None => return usize::MAX,
        }
    }
    usize::MAX
}

/// The islands whose sets meet set `j`, when the tables have them.
#[inline(always)]
pub(super) fn neighbors<'a>(r: crate::model::Routes<'a>, j: usize) -> Option<&'a [usize]> {
    let (a, b) = (*r.neighbor_start.get(j)?, *r.neighbor_start.get(j + 1)?);
    r.neighbors.get(a..b)
}

//! Sequential convex programming: obstacles and other non-concave safe-set
//! constraints replaced by tangent halfspaces at a reference trajectory,
//! re-linearized only when a round's plan fails verification (or on
//! request), as a real-time iteration.
use super::verify::PLAN_MARGIN;
use super::{Step, clamp_inside};
use crate::ipm;
use crate::model::{Model, SafeKind};
use crate::subproblem::{self, NO_SET, stage_offset};

impl<M: Model> Step<'_, '_, M> {
    /// Solves the subproblem for set `j`, verifying each SCP round's
    /// candidate; leaves the best verified one in `cand`/`cand_x` and
    /// returns its objective, if any, with the iterations spent either way.
    #[inline(always)]
    pub(super) fn solve_set(&mut self, j: usize, x: &[f64]) -> (Option<f64>, usize) {
        let mut result: Option<f64> = None;
        let mut its = 0;
        self.ws.u.copy_from_slice(self.ws.warm);
        // The reference for the linearization starts at the warm start's
        // predicted states.
        self.predict_into_ref();
        for round in 0..self.settings.scp_iters.max(1) {
            self.linearize();
            // The first round for the plan's own set starts from the plan's
            // slacks and duals, shifted one stage like the plan; a retry
            // starts from scratch.
            let warm = round == 0
                && self.st.has_duals
                && self.st.has_plan
                && j == self.st.plan_set
                && self.st.duals_waypoint == self.st.waypoint;
            if warm {
                self.shift_duals(j);
            }
            // The warm step's plan comes verified; otherwise the interior
            // point solves the same round.
            let kept = if warm { self.warm_step(j, x) } else { None };
            let (out, verified) = match kept {
                Some(out) => (out, true),
                None => {
                    let out = solve_stages!(self, j, self.settings.terminal_margin, warm);
                    its += out.iterations;
                    clamp_inside(self.ws.u, self.ws.lo, self.ws.hi, PLAN_MARGIN);
                    if !self.ws.u.iter().all(|v| v.is_finite()) {
                        break;
                    }
                    (out, self.verify(x, j, PLAN_MARGIN))
                }
            };
            // A cold solve whose duals exploded found the set out of reach;
            // re-linearizing at its plan would not bring it closer.
            if !verified && out.termination.no_feasible_point() && !warm {
                break;
            }
            if verified {
                let obj = out.objective;
                if result.is_none_or(|best| obj < best - 1e-12 * (1.0 + best.abs())) {
                    result = Some(obj);
                    self.ws.cand.copy_from_slice(self.ws.u);
                } else {
                    break;
                }
            }
            // Re-linearize at the candidate's predicted states if it failed
            // verification. A verified plan is refined only on request, and
            // only if another round would not solve the same problem again:
            // a round only changes the solution if a
            // linearized constraint is active (with all of them slack, the
            // convex optimum is optimal for any re-linearization that keeps
            // them slack), or if the reference moved.
            let active = self.linearized_active(j);
            let change = self.predict_into_ref();
            if verified
                && (!self.st.lab.switches().scp_refine
                    || !active
                    || change <= 1e-9 * (1.0 + crate::dense::amax(self.ws.ref_x)))
            {
                break;
            }
        }
        // `cand_x` must hold the states of `cand`.
        if result.is_some() {
            self.ws.u.copy_from_slice(self.ws.cand);
            self.verify(x, j, PLAN_MARGIN);
        }
        (result, its)
    }

    /// The filter's floor: the subproblem without a terminal set, first
    /// round, a relaxation of every set's first round (the same objective
    /// and linearization, one constraint fewer). A set whose plan costs no
    /// more, to the solver's accuracy, cannot be beaten by another set's
    /// first round. `None` when it did not converge.
    #[inline(always)]
    pub(super) fn filter_floor(&mut self, iterations: &mut usize) -> Option<f64> {
        self.ws.u.copy_from_slice(self.ws.warm);
        self.predict_into_ref();
        self.linearize();
        let out = solve_stages!(self, NO_SET, 0.0);
        *iterations += out.iterations;
        (out.converged() && out.objective.is_finite()).then_some(out.objective)
    }

    /// The tangent halfspaces of the linearized safe-set constraints at the
    /// reference: `−g(r) − ∇g(r)ᵀ(x − r) + margin ≤ 0` as `aᵀx + b ≤ 0`.
    #[inline(always)]
    pub(super) fn linearize(&mut self) {
        if self.model.dims().nonlinear {
            self.linearize_dynamics();
        }
        if self.st.robust {
            self.tighten();
        }
        if !self.st.linearized {
            return;
        }
        let d = self.model.dims();
        let (nx, ns) = (d.nx, d.n_safe);
        if nx == 0 || ns == 0 {
            return;
        }
        // Stage by stage through checked views and row iterators: the
        // optimizer cannot prove `((k − 1)·n_s + i)·nx` in bounds for larger
        // models, and the step path must hold no panic (tests/panic-check).
        // The rows are taken one at a time, not zipped (see
        // `ipm::riccati`'s forward pass).
        for k in 1..=d.horizon {
            let views = (
                self.ws.ref_x.get(k * nx..(k + 1) * nx),
                self.ws.lin_a.get_mut((k - 1) * ns * nx..k * ns * nx),
                self.ws.lin_b.get_mut((k - 1) * ns..k * ns),
            );
            let (Some(r), Some(rows), Some(bs)) = views else {
                break;
            };
            self.model.safe_values(r, self.ws.g);
            let mut rows = rows.chunks_exact_mut(nx);
            for (i, (b_out, g)) in bs.iter_mut().zip(self.ws.g.iter()).enumerate() {
                let Some(a) = rows.next() else {
                    break;
                };
                if self.model.safe_kind(i) == SafeKind::Concave {
                    continue;
                }
                self.model.safe_gradient(i, r, a);
                let mut b = -g + self.settings.safe_margin;
                for (a, r) in a.iter_mut().zip(r) {
                    b += *a * r;
                    *a = -*a;
                }
                *b_out = b;
            }
        }
    }

    /// A nonlinear model's dynamics linearized at the reference: stage `k`
    /// gets `A_k = ∂f/∂x`, `B_k = ∂f/∂u` at `(r_k, u_k)` and
    /// `c_k = f(r_k, u_k) − A_k r_k − B_k u_k`, so the linearization is exact
    /// at the reference (a real-time iteration: every plan is then verified
    /// on the exact map).
    #[inline(always)]
    fn linearize_dynamics(&mut self) {
        let d = self.model.dims();
        let (nx, nu) = (d.nx, d.nu);
        let nxi = subproblem::xi_len(d);
        for k in 0..d.horizon {
            let x = &self.ws.ref_x[k * nx..(k + 1) * nx];
            let u = &self.ws.u[k * nu..(k + 1) * nu];
            self.model.jacobian(x, u, self.ws.jac_a, self.ws.jac_b);
            self.model.step(x, u, self.ws.v4);
            let abar = &mut self.ws.abar[k * nxi * nxi..(k + 1) * nxi * nxi];
            let bbar = &mut self.ws.bbar[k * nxi * nu..(k + 1) * nxi * nu];
            let cbar = &mut self.ws.cbar[k * nxi..(k + 1) * nxi];
            abar.fill(0.0);
            bbar.fill(0.0);
            cbar.fill(0.0);
            for i in 0..nx {
                let mut c = self.ws.v4[i];
                for j in 0..nx {
                    let a = self.ws.jac_a[i * nx + j];
                    abar[i * nxi + j] = a;
                    c -= a * x[j];
                }
                for j in 0..nu {
                    let b = self.ws.jac_b[i * nu + j];
                    bbar[i * nu + j] = b;
                    c -= b * u[j];
                }
                cbar[i] = c;
            }
            if d.rate {
                for j in 0..nu {
                    bbar[(nx + j) * nu + j] = 1.0;
                }
            }
        }
    }

    /// With a tube: each safe-set constraint's tightening at stages 1 … N,
    /// `Σ_l ē_{k,l} |∂_l g(r_k)| + κ_k`, with the gradient frozen at the
    /// reference (the check of [`Step::verify`] uses the plan's own).
    #[inline(always)]
    fn tighten(&mut self) {
        let Some(t) = self.model.tube() else {
            return;
        };
        let d = self.model.dims();
        let (nx, ns) = (d.nx, d.n_safe);
        for k in 1..=d.horizon {
            let (Some(r), Some(e), Some(kappa)) = (
                self.ws.ref_x.get(k * nx..(k + 1) * nx),
                t.state.get(k * nx..(k + 1) * nx),
                t.safe.get(k * ns..(k + 1) * ns),
            ) else {
                return;
            };
            for (i, kappa) in kappa.iter().enumerate() {
                self.model.safe_gradient(i, r, self.ws.v3);
                let mut v = *kappa;
                for (e, g) in e.iter().zip(self.ws.v3.iter()) {
                    v += e * g.abs();
                }
                if let Some(slot) = self.ws.tight.get_mut((k - 1) * ns + i) {
                    *slot = v;
                }
            }
        }
    }

    /// Whether any linearized safe-set row of the last solve is within 1e-6
    /// of its bound.
    #[inline(always)]
    pub(super) fn linearized_active(&self, set: usize) -> bool {
        if !self.st.linearized {
            return false;
        }
        let d = self.model.dims();
        let c = self.work.constraint_values();
        (1..=d.horizon).any(|k| {
            let off = stage_offset(d, k, set);
            (0..d.n_safe).any(|i| {
                self.model.safe_kind(i) != SafeKind::Concave
                    && c.get(off + i).is_some_and(|v| *v > -1e-6)
            })
        })
    }

    /// `ref_x ←` the rollout of the current `u` from the state on the model;
    /// returns the largest change of any entry.
    #[inline(always)]
    pub(super) fn predict_into_ref(&mut self) -> f64 {
        let d = self.model.dims();
        let (nx, nu) = (d.nx, d.nu);
        let mut change = 0.0f64;
        self.ws.ref_x[..nx].copy_from_slice(self.ws.x_now);
        for k in 0..d.horizon {
            self.model.step(
                &self.ws.ref_x[k * nx..(k + 1) * nx],
                &self.ws.u[k * nu..(k + 1) * nu],
                self.ws.v4,
            );
            for i in 0..nx {
                let delta = self.ws.v4[i] - self.ws.ref_x[(k + 1) * nx + i];
                change = change.max(if delta < 0.0 { -delta } else { delta });
                self.ws.ref_x[(k + 1) * nx + i] = self.ws.v4[i];
            }
        }
        change
    }
}

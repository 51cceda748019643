//! When no new plan verifies: the previous plan shifted with the terminal
//! set's law appended (the construction in the proof of Theorem 1), else
//! the local law of a set containing the state, else a best-effort input
//! that says it is not certified. Also the answers to invalid states.
use super::verify::{INHERITED, PLAN_MARGIN};
use super::{Mode, Status, Step, clamp, clamp_inside, trace};
use crate::dense::{dot, matvec};
use crate::ipm;
use crate::model::Model;
use crate::subproblem::{self, NO_SET};

impl<M: Model> Step<'_, '_, M> {
    /// No new plan verified: Theorem 1's shifted plan, the local law, or a
    /// best-effort input, in that order.
    #[inline(always)]
    pub(super) fn fallback(&mut self, x: &[f64], u_out: &mut [f64]) -> Status {
        let d = self.model.dims();
        if self.st.has_plan {
            // `warm` holds the shifted plan; verify it from the actual state.
            self.ws.u.copy_from_slice(self.ws.warm);
            if self.verify(x, self.st.plan_set, INHERITED) {
                self.ws.plan.copy_from_slice(self.ws.u);
                self.ws.plan_x.copy_from_slice(self.ws.cand_x);
                self.st.since_solve += 1;
                // The stored duals belong to the plan before the shift.
                self.st.has_duals = false;
                let status = Status::Fallback {
                    steps_since_solve: self.st.since_solve,
                    set: self.st.plan_set,
                    robust: self.st.robust,
                };
                return self.apply(u_out, status);
            }
            self.st.has_plan = false;
        }
        if let Some(j) = (0..d.n_sets).find(|&j| self.model.h(j, x) >= 0.0) {
            self.model.local_law(j, x, self.ws.u_tmp);
            clamp(self.ws.u_tmp, self.model.u_lower(), self.model.u_upper());
            u_out[..d.nu].copy_from_slice(self.ws.u_tmp);
            self.remember(u_out);
            return Status::BackupLaw {
                set: j,
                robust: self.st.robust,
            };
        }
        self.best_effort(x, u_out)
    }

    /// Steers towards the nearest set with the terminal constraint dropped
    /// and a heavy terminal penalty instead.
    #[inline(always)]
    pub(super) fn best_effort(&mut self, x: &[f64], u_out: &mut [f64]) -> Status {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nxi = subproblem::xi_len(d);
        // The nearest set by h at the warm start's terminal state.
        let mut nearest = 0;
        let mut best_h = f64::NEG_INFINITY;
        for j in 0..d.n_sets {
            let hj = self.model.h(j, &self.ws.ref_x[n * nx..(n + 1) * nx]);
            if hj > best_h {
                best_h = hj;
                nearest = j;
            }
        }
        let mut violation = f64::INFINITY;
        if !self.st.lab.fail_solver() {
            self.stage_costs(Mode::Control, None);
            // w (x_N − x̄)ᵀP(x_N − x̄) added to the last stage pulls x_N into C_j.
            let set = self.model.terminal(nearest);
            let weight = 1e4 * (1.0 + trace(self.model.cost().p, nx));
            matvec(set.p, nx, nx, set.center, self.ws.v1);
            let q2 = nxi * nxi;
            for i in 0..nx {
                for j in 0..nx {
                    self.ws.cost_q[2 * q2 + i * nxi + j] += 2.0 * weight * set.p[i * nx + j];
                }
                self.ws.cost_qv[n * nxi + i] -= 2.0 * weight * self.ws.v1[i];
            }
            self.st.cost_constant += weight * dot(set.center, self.ws.v1);
            self.ws.u.copy_from_slice(self.ws.warm);
            // Up to `scp_iters` rounds, like a set's: a plan whose exact
            // rollout leaves the safe set (a linearization that was off, or
            // a solve that did not converge) is solved again, linearized at
            // its own states and started from it. Van der Pol's Monte Carlo
            // (mpcbf-sim/tests/polynomial.rs) met a start where one round's
            // input left the safe set by 7·10⁻⁴ and the second's kept it.
            for _ in 0..self.settings.scp_iters.max(1) {
                self.predict_into_ref();
                self.linearize();
                let _ = solve_stages!(self, NO_SET, 0.0);
                clamp_inside(self.ws.u, self.ws.lo, self.ws.hi, PLAN_MARGIN);
                let finite = self.ws.u.iter().all(|v| v.is_finite());
                if !finite || self.verify(x, NO_SET, PLAN_MARGIN) {
                    break;
                }
                // Another round only helps if it re-linearizes something.
                if !self.st.linearized && !self.model.dims().nonlinear {
                    break;
                }
            }
            // The rounds' last check verified these inputs, which left
            // their rollout in `cand_x`.
            if self.ws.u.iter().all(|v| v.is_finite()) {
                let xn = &self.ws.cand_x[n * nx..(n + 1) * nx];
                for j in 0..d.n_sets {
                    let v = (-self.model.h(j, xn)).max(0.0);
                    if v < violation {
                        violation = v;
                    }
                }
                u_out[..nu].copy_from_slice(&self.ws.u[..nu]);
                self.remember(u_out);
                return Status::NotCertified {
                    terminal_violation: violation,
                };
            }
        }
        // Nothing usable: hold the previous input (or the goal input),
        // clamped into the bounds.
        self.hold(u_out);
        Status::NotCertified {
            terminal_violation: violation,
        }
    }

    #[inline(always)]
    pub(super) fn invalid(&mut self, u_out: &mut [f64]) -> Status {
        let nu = self.model.dims().nu;
        if u_out.len() < nu {
            return Status::InvalidState;
        }
        if self.st.has_plan {
            // The plan's next input, u_1 (u_0 with a horizon of one), does
            // not depend on the state.
            let start = if self.model.dims().horizon > 1 { nu } else { 0 };
            u_out[..nu].copy_from_slice(&self.ws.plan[start..start + nu]);
            clamp(&mut u_out[..nu], self.model.u_lower(), self.model.u_upper());
        } else {
            self.hold(u_out);
        }
        Status::InvalidState
    }

    #[inline(always)]
    pub(super) fn hold(&mut self, u_out: &mut [f64]) {
        let nu = self.model.dims().nu;
        if self.st.has_prev_input {
            u_out[..nu].copy_from_slice(self.ws.u_prev);
        } else {
            u_out[..nu].copy_from_slice(self.model.cost().goal_input);
        }
        clamp(&mut u_out[..nu], self.model.u_lower(), self.model.u_upper());
    }

    #[inline(always)]
    pub(super) fn apply(&mut self, u_out: &mut [f64], status: Status) -> Status {
        let nu = self.model.dims().nu;
        u_out[..nu].copy_from_slice(&self.ws.plan[..nu]);
        self.remember(u_out);
        status
    }

    #[inline(always)]
    pub(super) fn remember(&mut self, u: &[f64]) {
        self.ws.u_prev.copy_from_slice(&u[..self.model.dims().nu]);
        self.st.has_prev_input = true;
    }
}

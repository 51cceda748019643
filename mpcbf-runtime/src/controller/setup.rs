//! What a step sets up before it solves: the workspace carved for the
//! call, the data computed once when the controller is built (the augmented
//! dynamics, `F_N`, the input bounds), and per step the state, the free
//! response, the warm start, the target the costs track and the stage
//! costs.

use super::workspace::{Areas, ControllerSizes};
use super::{Mode, Settings, State, Step};
use crate::ipm::Work;
use crate::model::{Dims, Model};
use crate::subproblem::{self, shape};

impl<'w, 's, M: Model> Step<'w, 's, M> {
    /// Carves `buf` into the controller's areas and the solver's work.
    #[inline(always)]
    pub(super) fn carve(
        model: &'w M,
        d: Dims,
        settings: Settings,
        buf: &'w mut [f64],
        st: State,
        work: &'s mut Option<Work<'w>>,
    ) -> Option<Self> {
        let (ws, rest) = Areas::carve(buf, ControllerSizes::of(d))?;
        Some(Step {
            model,
            settings,
            ws,
            work: work.insert(Work::new(rest, shape(d))?),
            st,
        })
    }

    #[inline(always)]
    pub(super) fn precompute(&mut self) {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nxi = subproblem::xi_len(d);
        let nu_t = n * nu;
        let (a, b, c) = (self.model.a(), self.model.b(), self.model.c());
        // A nonlinear model is linearized per stage in every SCP round
        // ([`Step::linearize_dynamics`]); its `F_N` is not built, and the
        // reachability test that reads it is off.
        if d.nonlinear {
            self.input_bounds();
            return;
        }
        // ξ = (x, u_prev): x⁺ = A x + B u + c, u_prev⁺ = u (or ξ = x
        // without a rate term).
        // Set-up code, run once: every index goes through `get`, so no panic
        // path depends on the optimizer seeing the dimensions (it does not
        // when a C entry point and `Storage` both call `Controller::new`).
        let ws = &mut self.ws;
        ws.abar.fill(0.0);
        ws.bbar.fill(0.0);
        ws.cbar.fill(0.0);
        let set = |m: &mut [f64], i: usize, v: f64| {
            if let Some(e) = m.get_mut(i) {
                *e = v;
            }
        };
        let at = |m: &[f64], i: usize| m.get(i).copied().unwrap_or(0.0);
        for i in 0..nx {
            for j in 0..nx {
                set(ws.abar, i * nxi + j, at(a, i * nx + j));
            }
            for j in 0..nu {
                set(ws.bbar, i * nu + j, at(b, i * nu + j));
            }
            set(ws.cbar, i, at(c, i));
        }
        if d.rate {
            for j in 0..nu {
                set(ws.bbar, (nx + j) * nu + j, 1.0);
            }
        }
        // F_N's block k is A^{N−1−k} B, built from the last block back.
        for k in (0..n).rev() {
            for i in 0..nx {
                for j in 0..nu {
                    let v = if k == n - 1 {
                        at(b, i * nu + j)
                    } else {
                        let mut v = 0.0;
                        for l in 0..nx {
                            v += at(a, i * nx + l) * at(ws.f_n, l * nu_t + (k + 1) * nu + j);
                        }
                        v
                    };
                    set(ws.f_n, i * nu_t + k * nu + j, v);
                }
            }
        }
        self.input_bounds();
    }

    /// The bounds of `U`, tightened by the tube when there is one.
    #[inline(always)]
    pub(super) fn input_bounds(&mut self) {
        let d = self.model.dims();
        let (nu, n) = (d.nu, d.horizon);
        let (lo, hi) = (self.model.u_lower(), self.model.u_upper());
        for k in 0..n {
            for i in 0..nu {
                self.ws.lo[k * nu + i] = lo[i];
                self.ws.hi[k * nu + i] = hi[i];
            }
        }
        // With a tube, stage k's inputs keep T_k of room on both sides.
        if let Some(t) = self.model.tube()
            && self.st.robust
        {
            for (i, t) in t.inputs.iter().enumerate().take(n * nu) {
                self.ws.lo[i] += t;
                self.ws.hi[i] -= t;
            }
        }
    }

    /// What every solve of a step shares: the state, the free response, the
    /// warm start and the stage costs.
    #[inline(always)]
    pub(super) fn begin(&mut self, x: &[f64], mode: Mode, u_ref: Option<&[f64]>) {
        let d = self.model.dims();
        let nx = d.nx;
        self.ws.x_now.copy_from_slice(&x[..nx]);
        self.ws.xi0[..nx].copy_from_slice(&x[..nx]);
        for i in 0..subproblem::xi_len(d) - nx {
            self.ws.xi0[nx + i] = if self.st.has_prev_input {
                self.ws.u_prev[i]
            } else {
                0.0
            };
        }
        // Free response e_N (U = 0) from x.
        self.ws.v1.copy_from_slice(&x[..nx]);
        self.ws.u_tmp.fill(0.0);
        for _ in 0..d.horizon {
            self.model.step(self.ws.v1, self.ws.u_tmp, self.ws.v2);
            self.ws.v1.copy_from_slice(self.ws.v2);
        }
        self.ws.e_n.copy_from_slice(self.ws.v1);
        self.warm_start(x);
        self.stage_costs(mode, u_ref);
    }

    /// The island this step's stage costs track (`None`: the goal) and its
    /// target state in `target`, `target_u`: on a routed step
    /// ([`Step::routed`]) whose route leads through another island first,
    /// that island's center; otherwise the goal.
    #[inline(always)]
    pub(super) fn choose_target(&mut self, mode: Mode) {
        self.st.waypoint = self.st.lab.probe();
        if self.st.waypoint.is_none()
            && mode == Mode::Control
            && self.routed(mode)
            && let Some(r) = self.routes()
            && let Some(&next) = r.next.get(self.st.plan_set)
            && next != r.goal
        {
            self.st.waypoint = Some(next);
        }
        // The follower's steering tracks its island's launch point: the
        // center, or the point its approach leads to.
        let mut point = None;
        if let Some((w, p)) = self.follow_waypoint(self.ws.x_now) {
            self.st.waypoint = Some(w);
            point = p;
        }
        // Zipped, not `copy_from_slice`, which panics on a model whose
        // tables are shorter than its dimensions say.
        let d = self.model.dims();
        let (x, u) = match (self.st.waypoint, point) {
            (_, Some(p)) => (p.state, p.input),
            // With a reference the target is its last stage, which the
            // cost floor (`Step::cost_floor`) measures the terminal term
            // about; the stage costs read the whole reference.
            (None, None) if self.st.reference && mode == Mode::Control => (
                self.ws.xref.get(d.horizon * d.nx..).unwrap_or(&[]),
                self.ws.uref.get((d.horizon - 1) * d.nu..).unwrap_or(&[]),
            ),
            (None, None) if self.st.goal == 0 => {
                let cost = self.model.cost();
                (cost.goal, cost.goal_input)
            }
            (None, None) => match self.model.goal(self.st.goal) {
                Some(g) => (g.state, g.input),
                None => {
                    let cost = self.model.cost();
                    (cost.goal, cost.goal_input)
                }
            },
            (Some(w), None) => {
                let set = self.model.terminal(w);
                (set.center, set.input)
            }
        };
        for (t, v) in self.ws.target.iter_mut().zip(x) {
            *t = *v;
        }
        for (t, v) in self.ws.target_u.iter_mut().zip(u) {
            *t = *v;
        }
    }

    /// Fills the stage costs of this step (see [`subproblem::Costs::fill`]).
    #[inline(always)]
    pub(super) fn stage_costs(&mut self, mode: Mode, u_ref: Option<&[f64]>) {
        self.choose_target(mode);
        let objective = match mode {
            Mode::Control => subproblem::Objective::Track {
                previous_input: self.st.has_prev_input,
                goal: self.ws.target,
                goal_input: self.ws.target_u,
                reference: (self.st.reference && self.st.waypoint.is_none())
                    .then_some((&*self.ws.xref, &*self.ws.uref)),
            },
            Mode::Filter => subproblem::Objective::Filter {
                u_ref,
                warm: self.ws.warm,
                regularization: self.settings.filter_regularization,
            },
        };
        let mut costs = subproblem::Costs {
            q: &mut *self.ws.cost_q,
            m: &mut *self.ws.cost_m,
            r: &mut *self.ws.cost_r,
            qv: &mut *self.ws.cost_qv,
            rv: &mut *self.ws.cost_rv,
            constant: 0.0,
        };
        costs.fill(self.model, objective, self.ws.v1);
        self.st.cost_constant = costs.constant;
        // The Hessian depends on the mode and, at stage 0, on whether the
        // previous input is known; the linear terms do not enter the key.
        self.st.warm_key = match mode {
            Mode::Control => 1 + u64::from(self.st.has_prev_input),
            Mode::Filter => 3,
        };
    }
}

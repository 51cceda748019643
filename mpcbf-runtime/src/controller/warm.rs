//! Warm starts: the inputs from the shifted plan (or a set's local law),
//! the slacks and duals of the plan's solve, shifted one stage, and the
//! warm step that tries the plan's active set before the interior point.
use super::lab::WarmFault;
use super::verify::PLAN_MARGIN;
use super::{Step, clamp, clamp_inside};
use crate::ipm;
use crate::model::Model;
use crate::subproblem;

impl<M: Model> Step<'_, '_, M> {
    /// The warm start: the shifted verified plan with the set's law
    /// appended, or else the law of a set containing the state rolled out,
    /// or else the goal input.
    #[inline(always)]
    pub(super) fn warm_start(&mut self, x: &[f64]) {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        if self.st.has_plan {
            self.shifted_plan(x);
            return;
        }
        let inside = (0..d.n_sets).find(|&j| self.model.h(j, x) >= 0.0);
        self.ws.ref_x[..nx].copy_from_slice(&x[..nx]);
        for k in 0..n {
            match inside {
                Some(j) => {
                    self.model
                        .local_law(j, &self.ws.ref_x[k * nx..(k + 1) * nx], self.ws.u_tmp);
                }
                None => self.ws.u_tmp.copy_from_slice(self.model.cost().goal_input),
            }
            clamp(self.ws.u_tmp, self.model.u_lower(), self.model.u_upper());
            self.ws.warm[k * nu..(k + 1) * nu].copy_from_slice(self.ws.u_tmp);
            let (head, tail) = self.ws.ref_x.split_at_mut((k + 1) * nx);
            self.model
                .step(&head[k * nx..], self.ws.u_tmp, &mut tail[..nx]);
        }
    }

    /// `warm ← (u_1, …, u_{N−1}, u_N)` from the plan, with `u_N` the
    /// terminal set's law at `x_N` (the goal input for a horizon-only plan).
    /// With a tube, the construction of the robust Theorem 1 instead
    /// (docs/robust.md): from the measured `x`, each input is corrected by
    /// the tube gain times the drift of its state from the plan's,
    /// `v'_k = u_{k+1} + K_t (z'_k − x_{k+1})`, and the law is applied at
    /// the drifted `z'_{N−1}`.
    #[inline(always)]
    pub(super) fn shifted_plan(&mut self, x: &[f64]) {
        if self.st.robust
            && let Some(t) = self.model.tube()
        {
            self.corrected_shift(x, t.gain);
            return;
        }
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nu_t = n * nu;
        self.ws.warm[..nu_t - nu].copy_from_slice(&self.ws.plan[nu..]);
        if self.st.plan_set < d.n_sets {
            self.model.local_law(
                self.st.plan_set,
                &self.ws.plan_x[n * nx..(n + 1) * nx],
                self.ws.u_tmp,
            );
        } else {
            self.ws.u_tmp.copy_from_slice(self.model.cost().goal_input);
        }
        clamp(self.ws.u_tmp, self.model.u_lower(), self.model.u_upper());
        self.ws.warm[nu_t - nu..].copy_from_slice(self.ws.u_tmp);
    }

    /// The robust shifted plan (see [`Step::shifted_plan`]).
    #[inline(always)]
    fn corrected_shift(&mut self, x: &[f64], gain: &[f64]) {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        // z' in v1, its successor in v2.
        self.ws.v1.copy_from_slice(&x[..nx]);
        for k in 0..n {
            if k + 1 < n {
                for i in 0..nu {
                    let mut v = self.ws.plan[(k + 1) * nu + i];
                    for l in 0..nx {
                        let drift = self.ws.v1[l] - self.ws.plan_x[(k + 1) * nx + l];
                        v += gain.get(i * nx + l).copied().unwrap_or(0.0) * drift;
                    }
                    self.ws.u_tmp[i] = v;
                }
            } else if self.st.plan_set < d.n_sets {
                self.model
                    .local_law(self.st.plan_set, self.ws.v1, self.ws.u_tmp);
            } else {
                self.ws.u_tmp.copy_from_slice(self.model.cost().goal_input);
            }
            clamp(self.ws.u_tmp, self.model.u_lower(), self.model.u_upper());
            self.ws.warm[k * nu..(k + 1) * nu].copy_from_slice(self.ws.u_tmp);
            self.model.step(self.ws.v1, self.ws.u_tmp, self.ws.v2);
            self.ws.v1.copy_from_slice(self.ws.v2);
        }
    }

    /// Stores the slacks and duals of the last solve as the plan's.
    #[inline(always)]
    pub(super) fn keep_duals(&mut self) {
        let d = self.work.duals();
        if d.s.len() == self.ws.plan_s.len()
            && d.z.len() == self.ws.plan_z.len()
            && d.zb.len() == self.ws.plan_zb.len()
        {
            self.ws.plan_s.copy_from_slice(d.s);
            self.ws.plan_z.copy_from_slice(d.z);
            self.ws.plan_zb.copy_from_slice(d.zb);
            self.st.has_duals = true;
            self.st.duals_waypoint = self.st.waypoint;
        } else {
            self.st.has_duals = false;
        }
    }

    /// The plan's slacks and duals shifted one stage earlier, like the plan
    /// itself, into `warm_s`, `warm_z`, `warm_zb` (see
    /// [`subproblem::shift_duals`]).
    #[inline(always)]
    pub(super) fn shift_duals(&mut self, j: usize) {
        let w = &mut self.ws;
        let plan = ipm::Duals {
            s: w.plan_s,
            z: w.plan_z,
            zb: w.plan_zb,
        };
        subproblem::shift_duals(
            self.model.dims(),
            j,
            plan,
            (&mut *w.warm_s, &mut *w.warm_z, &mut *w.warm_zb),
        );
    }

    /// The warm step for the plan's own set `j` (`ipm::warm_step`), from
    /// the shifted plan in `u` and the shifted duals: its plan, clamped and
    /// verified like any solver's (`cand_x` then holds its states), and its
    /// outcome if it passed the interior point's convergence test and
    /// verified; otherwise `None`, with `u` back at the warm start, and the
    /// interior point runs.
    #[inline(always)]
    pub(super) fn warm_step(&mut self, j: usize, x: &[f64]) -> Option<ipm::Outcome> {
        if !self.st.lab.switches().warm_step {
            return None;
        }
        let key = self.st.warm_key;
        let fault = self.st.lab.warm_fault();
        let start = ipm::Duals {
            s: &*self.ws.warm_s,
            z: &*self.ws.warm_z,
            zb: &*self.ws.warm_zb,
        };
        let cache = &mut *self.ws.warm_cache;
        let solver = self.settings.solver;
        let result = with_stages!(self, j, self.settings.terminal_margin, |problem, u| {
            #[cfg(feature = "lab")]
            if fault == Some(WarmFault::StaleFactors) {
                ipm::warm_step_spoiled(problem, &mut *self.work, cache, key, u, &solver, start)
            } else {
                ipm::warm_step(problem, &mut *self.work, cache, key, u, &solver, start)
            }
            #[cfg(not(feature = "lab"))]
            ipm::warm_step(problem, &mut *self.work, cache, key, u, &solver, start)
        });
        let out = match result {
            ipm::Warm::Accepted(out) => out,
            ipm::Warm::Refused(why) => {
                self.st.lab.refused(Some(why));
                self.ws.u.copy_from_slice(self.ws.warm);
                return None;
            }
        };
        clamp_inside(self.ws.u, self.ws.lo, self.ws.hi, PLAN_MARGIN);
        let verified = self.ws.u.iter().all(|v| v.is_finite())
            && self.verify(x, j, PLAN_MARGIN)
            && fault != Some(WarmFault::Verification);
        if !verified {
            self.st.lab.refused(None);
            self.ws.u.copy_from_slice(self.ws.warm);
            return None;
        }
        self.st.work.subproblems += 1;
        self.st.work.warm_steps += 1;
        self.st.lab.kept(out.iterations);
        Some(out)
    }
}

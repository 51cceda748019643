//! The step's outline (`Step::run`): validate the input, plan the step's
//! costs, try the terminal sets in order (skipping the ones the sound tests
//! rule out, and in filter mode stopping at the floor), let the route
//! follower keep its bound, and apply the best verified plan or fall back.

use super::{Mode, Status, Step};
use crate::model::Model;

/// Sets a filter step solves before its floor (`Step::filter_floor`).
const FLOOR_AFTER: usize = 1;

impl<'w, 's, M: Model> Step<'w, 's, M> {
    /// Whether a plan of cost `obj` is at the filter's floor `f`, to twice
    /// the duality-gap tolerance of either solve: no other set's first
    /// round can do better by more than the solver's accuracy.
    #[inline(always)]
    fn at_floor(&self, obj: f64, f: f64) -> bool {
        obj <= f + 2.0 * self.settings.solver.gap_tol * (1.0 + f.abs())
    }

    #[inline(always)]
    pub(super) fn run(&mut self, x: &[f64], u_ref: Option<&[f64]>, u_out: &mut [f64]) -> Status {
        let d = self.model.dims();
        let (nx, nu) = (d.nx, d.nu);
        if x.len() < nx || u_out.len() < nu || x[..nx].iter().any(|v| !v.is_finite()) {
            return self.invalid(u_out);
        }
        if let Some(r) = u_ref
            && (r.len() < nu || r[..nu].iter().any(|v| !v.is_finite()))
        {
            return self.invalid(u_out);
        }
        let mode = if u_ref.is_some() {
            Mode::Filter
        } else {
            Mode::Control
        };
        self.follow_begin(x, mode);
        self.begin(x, mode, u_ref);
        #[cfg(feature = "lab")]
        if !self.st.lab.switches().terminal_sets {
            return self.horizon_only(x, u_out);
        }

        let mut found: Option<(usize, f64)> = None;
        let mut iterations = 0;
        // The reachability test's directions start afresh after a reset,
        // so a replay from a reset does the same work.
        if !self.st.has_sep {
            self.ws.sep.fill(0.0);
            self.st.has_sep = true;
        }
        // On a route, the sets on the way are tried first and the others
        // only if none of those verifies (`Switches::route`).
        let routed = self.routed(mode);
        // The filter's floor (`Step::filter_floor`), solved once a set has
        // a plan and another is due, for linear dynamics: on the polynomial
        // specs' filter scenarios it was rarely reached and cost more solves
        // than it saved (Van der Pol's `free_cycle`: 861 against 771).
        let mut floor: Option<Option<f64>> = None;
        let mut solved = 0;
        let mut at_floor = false;
        for pass in 0..2 {
            if self.st.lab.fail_solver() || at_floor || (pass == 1 && (found.is_some() || !routed))
            {
                break;
            }
            for rank in 0..d.n_sets {
                if at_floor {
                    break;
                }
                let j = self.set_by_rank(rank);
                if routed && self.on_route(mode, j) != (pass == 0) {
                    continue;
                }
                // The plan's own set needs no test: by Theorem 1 the
                // shifted plan reaches it (on the exact model; with model
                // error a wrong guess only costs a solve, as the test never
                // removes one).
                let own = self.st.has_plan && j == self.st.plan_set;
                if self.st.lab.switches().skip_unreachable && !own && !self.reachable(j) {
                    continue;
                }
                // A set whose cost floor is no lower than the best verified
                // plan's cost cannot win (controller mode only: the filter's
                // objective has no terminal term).
                if let Some((_, best)) = found
                    && mode == Mode::Control
                    && self.cost_floor(j) >= best
                {
                    continue;
                }
                if mode == Mode::Filter
                    && !d.nonlinear
                    && !self.st.lab.no_floor()
                    && floor.is_none()
                    && solved >= FLOOR_AFTER
                    && let Some((_, best)) = found
                {
                    let f = self.filter_floor(&mut iterations);
                    floor = Some(f);
                    if f.is_some_and(|f| self.at_floor(best, f)) {
                        break;
                    }
                }
                let (candidate, its) = self.solve_set(j, x);
                iterations += its;
                solved += 1;
                if candidate.is_none() {
                    self.learn_separation(j);
                }
                if let Some(obj) = candidate {
                    let better = match found {
                        None => true,
                        Some(best) => self.beats(mode, (j, obj), best),
                    };
                    if let Some(Some(f)) = floor
                        && self.at_floor(obj, f)
                    {
                        at_floor = true;
                    }
                    if better {
                        found = Some((j, obj));
                        self.ws.best.copy_from_slice(self.ws.cand);
                        self.ws.best_x.copy_from_slice(self.ws.cand_x);
                        // The work still holds the solve of this candidate
                        // (a verified round ends the set's rounds); only a
                        // step that finds a plan gets here, so these always
                        // belong to the plan that will be stored.
                        self.keep_duals();
                    }
                }
            }
        }
        if let Some((j, _)) = found
            && !self.follow_accepts(mode, j)
            && let Some(status) = self.follow_step(x, mode, u_out)
        {
            return status;
        }
        if let Some((j, _)) = found {
            self.ws.plan.copy_from_slice(self.ws.best);
            self.ws.plan_x.copy_from_slice(self.ws.best_x);
            self.st.has_plan = true;
            self.st.plan_set = j;
            self.st.since_solve = 0;
            let robust = self.st.robust;
            return self.apply(
                u_out,
                Status::Optimal {
                    set: j,
                    iterations,
                    robust,
                },
            );
        }
        if let Some(status) = self.follow_step(x, mode, u_out) {
            return status;
        }
        self.fallback(x, u_out)
    }
}

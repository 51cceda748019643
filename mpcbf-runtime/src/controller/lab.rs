//! The lab's view of a controller (feature `lab`): the switches that build
//! the baselines MPCBF is compared against, fault injection, and the probes
//! that tests, benchmarks and the build-time island graph use. None of it
//! is part of the firmware API, and without the feature the controller's
//! state holds none of its fields ([`LabState`] is empty and answers with
//! the firmware's constants, which the optimizer folds away).

#[cfg(feature = "lab")]
use super::verify::PLAN_MARGIN;
#[cfg(feature = "lab")]
use super::workspace::{Areas, ControllerSizes};
#[cfg(feature = "lab")]
use super::{Controller, Mode, Status, StepWork, area, clamp_inside, tube_fits};
#[cfg(feature = "lab")]
use crate::model::Model;
#[cfg(feature = "lab")]
use crate::subproblem::NO_SET;
// `solve_stages!` names these at its call site.
#[cfg(feature = "lab")]
use crate::{ipm, subproblem};

/// The parts of MPCBF the lab can turn off, to build a baseline or to
/// measure one part of a step. Firmware runs with [`Switches::FIRMWARE`],
/// which the build without the `lab` feature fixes as constants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Switches {
    /// Whether the last predicted state must lie in a terminal set. On in
    /// firmware. Off gives classic MPC, the baseline the MPCBF paper
    /// compares against: plans are verified over the horizon only, steps
    /// report [`Status::HorizonOnly`], and nothing is guaranteed beyond the
    /// horizon.
    pub terminal_sets: bool,
    /// Whether to plan with the model's tube when it has one (a spec with a
    /// `disturbance` section). On in firmware. Off gives the nominal
    /// controller, which is safe only for the exact model: the comparison
    /// baseline of `compare` under a disturbance.
    pub robust: bool,
    /// Whether to skip terminal sets the reachability test proves out of
    /// reach from the current state within N steps (`controller::select`).
    /// On in firmware. The test is sound (a skipped set has no admissible
    /// plan ending in it, so its solve could never verify), so turning it
    /// off changes only the work of a step (and the iteration count its
    /// status reports), never its input or the set chosen; the switch is
    /// there to show that, and to measure the test.
    pub skip_unreachable: bool,
    /// Whether to follow the island graph's routes ([`Model::routes`]) in
    /// controller mode. On in firmware. While the plan ends in an island
    /// whose route to the goal's island leads through another, the stage
    /// costs track that next island's center instead of the goal, and a
    /// step first tries only the sets on the way (the plan's, the next and
    /// the goal's), the others only if none of those verifies. The
    /// constraints are those of eq. 9 either way, so safety is unchanged;
    /// off gives the controller that tracks the goal alone.
    pub route: bool,
    /// Whether routed steps also keep the route follower's bound on the
    /// steps to the goal's island ([`Model::routes`]' `arrival`;
    /// docs/routing.md, "Arrival"). On in firmware. The follower only
    /// chooses among verified plans, so safety is unchanged; off gives the
    /// routed controller without the bound, for comparison.
    pub follow: bool,
    /// Whether a round whose plan verified is also followed by another
    /// (re-linearized at the plan, while rounds are left and a linearized
    /// constraint is active). Off in firmware: the next control step
    /// re-linearizes at the shifted plan anyway (a real-time iteration), so
    /// the extra round buys little: on the specs' closed loops it changes
    /// the costs by at most 0.6 % for 21–94 % more iterations.
    pub scp_refine: bool,
    /// Whether the plan's own set is first tried by the warm step
    /// (`ipm::warm_step`): its last active set solved over cached factors,
    /// kept only if it passes the interior point's convergence test and
    /// verifies. On in firmware. Off runs the interior point on every
    /// subproblem, the baseline the warm step is held equal to.
    pub warm_step: bool,
}

impl Switches {
    /// What firmware runs: every part of MPCBF on, no refinement round.
    pub const FIRMWARE: Switches = Switches {
        terminal_sets: true,
        robust: true,
        skip_unreachable: true,
        route: true,
        follow: true,
        scp_refine: false,
        warm_step: true,
    };
}

impl Default for Switches {
    fn default() -> Self {
        Switches::FIRMWARE
    }
}

/// A fault the lab injects into the warm step, to hold its refusal paths
/// to account ([`Controller::inject_warm_fault`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(not(feature = "lab"), allow(dead_code))]
pub enum WarmFault {
    /// The cached factors are spoiled before every warm step (the key
    /// kept): the convergence test must refuse every step they give.
    StaleFactors,
    /// Every warm step's plan counts as failing verification.
    Verification,
}

/// What the lab hooks keep between calls.
#[cfg(feature = "lab")]
#[derive(Debug, Clone, Copy)]
pub(super) struct LabState {
    /// The parts of MPCBF on ([`Controller::set_switches`]).
    pub(super) switches: Switches,
    /// Fault injection: every solve fails.
    pub(super) fail_solver: bool,
    /// The filter solves every set it would without its floor.
    pub(super) no_floor: bool,
    /// The island [`Controller::route_probe`] tracks (`None` outside it).
    pub(super) probe: Option<usize>,
    /// Interior-point iterations of the last `solve_subproblem`.
    pub(super) last_iterations: usize,
    /// Whether the last `solve_subproblem` stopped with no feasible point.
    pub(super) last_infeasible: bool,
    /// The fault injected into the warm step.
    pub(super) warm_fault: Option<WarmFault>,
    /// The warm steps tried since the controller was built.
    pub(super) warm: WarmStats,
}

/// What the warm step did since the controller was built (the lab's
/// [`Controller::warm_stats`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg(feature = "lab")]
pub struct WarmStats {
    /// Warm steps kept.
    pub kept: usize,
    /// Their solves on an active set, summed (`ipm::Outcome::iterations`).
    pub rounds: usize,
    /// Refused, per reason: `ipm::Refusal`'s five in declaration order
    /// (not applicable, curved, too many, singular, not optimal), then
    /// those whose plan failed verification.
    pub refused: [usize; 6],
}

#[cfg(feature = "lab")]
impl Default for LabState {
    fn default() -> Self {
        LabState {
            switches: Switches::FIRMWARE,
            fail_solver: false,
            no_floor: false,
            probe: None,
            last_iterations: 0,
            last_infeasible: false,
            warm_fault: None,
            warm: WarmStats::default(),
        }
    }
}

/// Without the feature there is nothing to keep: the step path reads the
/// answers below, constants the optimizer folds away.
#[cfg(not(feature = "lab"))]
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct LabState;

#[cfg(not(feature = "lab"))]
impl LabState {
    /// Solves are never failed on purpose.
    #[inline(always)]
    pub(super) fn fail_solver(&self) -> bool {
        false
    }
    /// No route probe is under way.
    #[inline(always)]
    pub(super) fn probe(&self) -> Option<usize> {
        None
    }
    /// The filter's floor is always on.
    #[inline(always)]
    pub(super) fn no_floor(&self) -> bool {
        false
    }
    /// The firmware's switches.
    #[inline(always)]
    pub(super) fn switches(&self) -> Switches {
        Switches::FIRMWARE
    }
    /// No fault in the warm step.
    #[inline(always)]
    pub(super) fn warm_fault(&self) -> Option<WarmFault> {
        None
    }
    /// Nothing is counted.
    #[inline(always)]
    pub(super) fn refused(&mut self, _why: Option<crate::ipm::Refusal>) {}
    /// Nothing is counted.
    #[inline(always)]
    pub(super) fn kept(&mut self, _rounds: usize) {}
}

#[cfg(feature = "lab")]
impl LabState {
    /// Whether every solve fails ([`Controller::inject_solver_failure`]).
    #[inline(always)]
    pub(super) fn fail_solver(&self) -> bool {
        self.fail_solver
    }
    /// The island a route probe tracks.
    #[inline(always)]
    pub(super) fn probe(&self) -> Option<usize> {
        self.probe
    }
    /// Whether the filter's floor is off ([`Controller::disable_filter_floor`]).
    #[inline(always)]
    pub(super) fn no_floor(&self) -> bool {
        self.no_floor
    }
    /// The parts of MPCBF on.
    #[inline(always)]
    pub(super) fn switches(&self) -> Switches {
        self.switches
    }
    /// The fault injected into the warm step.
    #[inline(always)]
    pub(super) fn warm_fault(&self) -> Option<WarmFault> {
        self.warm_fault
    }
    /// Counts a refused warm step: by the solver (`Some`) or by
    /// verification (`None`).
    #[inline(always)]
    pub(super) fn refused(&mut self, why: Option<crate::ipm::Refusal>) {
        let i = why.map_or(5, |r| r as usize);
        if let Some(n) = self.warm.refused.get_mut(i) {
            *n += 1;
        }
    }
    /// Counts a kept warm step and its rounds.
    #[inline(always)]
    pub(super) fn kept(&mut self, rounds: usize) {
        self.warm.kept += 1;
        self.warm.rounds += rounds;
    }
}

#[cfg(feature = "lab")]
impl<'w, M: Model> Controller<'w, M> {
    /// Turns parts of MPCBF off (or back on) to build a baseline
    /// ([`Switches`]); the plan is forgotten, as by [`Controller::reset`].
    pub fn set_switches(&mut self, switches: Switches) {
        self.st.lab.switches = switches;
        self.st.robust = switches.robust && self.model.tube().is_some_and(|t| tube_fits(t, self.d));
        self.reset();
        // The input box keeps the tube's room only for a robust controller,
        // and `new` set it up for the firmware's switches.
        let mut work = None;
        if let Some(mut s) = self.view(&mut work) {
            s.input_bounds();
        }
    }

    /// The parts of MPCBF on.
    pub fn switches(&self) -> Switches {
        self.st.lab.switches
    }

    /// Injects a fault into every later warm step (`None` clears it): the
    /// tests of its refusal paths.
    pub fn inject_warm_fault(&mut self, fault: Option<WarmFault>) {
        self.st.lab.warm_fault = fault;
    }

    /// What the warm step did since the controller was built.
    pub fn warm_stats(&self) -> WarmStats {
        self.st.lab.warm
    }

    /// The solver work of the last [`Controller::step`] or
    /// [`Controller::filter`] call (zero after an invalid state), for
    /// benchmarks and the budget tests.
    pub fn last_work(&self) -> StepWork {
        self.st.work
    }

    /// Whether the subproblems are solved with the model's written-out
    /// kernels (`ipm::Kernels`: generated code for affine dynamics), as
    /// opposed to the generic products. Both give the same plans
    /// (docs/runtime.md, "The generated solver").
    pub fn solver_written(&self) -> bool {
        self.st.written
    }

    /// Makes every subproblem solve fail, to exercise the fallback path in
    /// tests and fault-injection runs.
    pub fn inject_solver_failure(&mut self, on: bool) {
        self.st.lab.fail_solver = on;
    }

    /// Turns the safety filter's floor off (docs/routing.md, "The filter"),
    /// so that a test can hold the filter with it to the one without.
    pub fn disable_filter_floor(&mut self, off: bool) {
        self.st.lab.no_floor = off;
    }

    /// Fault injection: overwrites the stored plan (its inputs and predicted
    /// states, the source of the next warm start and of the Theorem 1
    /// fallback) with `value`, as a memory fault would. The next step must
    /// notice: the corrupted plan fails verification and is never applied.
    pub fn inject_plan_corruption(&mut self, value: f64) {
        let mut work = None;
        if let Some(s) = self.view(&mut work) {
            s.ws.plan.fill(value);
            s.ws.plan_x.fill(value);
        }
    }

    /// For tests and benchmarks: sets up the convex subproblem of terminal
    /// set `j` from state `x` exactly as the first SCP round of
    /// [`Controller::step`] does (same warm start, same linearization),
    /// solves it once without verification, and returns its objective (the
    /// eq. 9 cost of the solution) if the solver converged.
    /// [`Controller::subproblem`] then exposes its data.
    pub fn solve_subproblem(&mut self, x: &[f64], j: usize) -> Option<f64> {
        if !self.probe_fits(x, j) {
            return None;
        }
        let mut work = None;
        let mut s = self.view(&mut work)?;
        s.begin(x, Mode::Control, None);
        s.ws.u.copy_from_slice(s.ws.warm);
        s.predict_into_ref();
        s.linearize();
        let out = solve_stages!(s, j, s.settings.terminal_margin);
        s.st.lab.last_iterations = out.iterations;
        s.st.lab.last_infeasible = out.termination.no_feasible_point();
        self.st = s.st;
        out.converged().then_some(out.objective)
    }

    /// For tests: whether the reachability test a step runs before solving
    /// terminal set `j` lets it through from state `x` (`false`: no input
    /// sequence in the box ends in `C_j` after N steps, and the set is
    /// skipped). The search starts cold, as on a step after a reset. Like
    /// [`Controller::solve_subproblem`] it overwrites the step's scratch
    /// (the warm start), not the stored plan. `None` for a bad state or set.
    pub fn set_reachable(&mut self, x: &[f64], j: usize) -> Option<bool> {
        if !self.probe_fits(x, j) {
            return None;
        }
        let mut work = None;
        let mut s = self.view(&mut work)?;
        s.begin(x, Mode::Control, None);
        s.ws.sep.fill(0.0);
        let out = s.reachable(j);
        self.st = s.st;
        Some(out)
    }

    /// The edge test of the island graph (build time, docs/routing.md):
    /// from state `x`, with no plan and no previous input, whether a plan
    /// ending in `C_k` verifies on the exact model, its stage costs
    /// tracking `C_k`'s center. Runs what a step runs for one set (the
    /// reachability test, the SCP rounds, the verification) and returns the
    /// verified plan's eq. 9 cost. Forgets the plan, as [`Controller::reset`]
    /// does. `None` for a bad state or set, or when no plan verifies.
    pub fn route_probe(&mut self, x: &[f64], k: usize) -> Option<f64> {
        self.route_plan(x, k, &mut [], &mut [])
    }

    /// [`Controller::route_probe`], also writing the verified plan: its
    /// inputs `u_0 … u_{N−1}` into `inputs` and its exact-model rollout
    /// `x_0 = x, …, x_N` into `states`, when they are long enough (the
    /// launch sets of docs/routing.md start from this plan).
    pub fn route_plan(
        &mut self,
        x: &[f64],
        k: usize,
        inputs: &mut [f64],
        states: &mut [f64],
    ) -> Option<f64> {
        if !self.probe_fits(x, k) {
            return None;
        }
        self.reset();
        let mut work = None;
        let mut s = self.view(&mut work)?;
        s.st.lab.probe = Some(k);
        s.ws.sep.fill(0.0);
        s.st.has_sep = true;
        s.begin(x, Mode::Control, None);
        let reachable = !s.st.lab.switches.skip_unreachable || s.reachable(k);
        let out = if reachable && !s.st.lab.fail_solver {
            s.solve_set(k, x).0
        } else {
            None
        };
        // The rounds leave the verified inputs in `cand`; their rollout is
        // redone, as the last verification may have been a later round's.
        if out.is_some() && inputs.len() >= s.ws.cand.len() && states.len() >= s.ws.cand_x.len() {
            s.ws.u.copy_from_slice(s.ws.cand);
            if s.verify(x, k, super::verify::PLAN_MARGIN) {
                inputs[..s.ws.cand.len()].copy_from_slice(s.ws.cand);
                states[..s.ws.cand_x.len()].copy_from_slice(s.ws.cand_x);
            }
        }
        s.st.lab.probe = None;
        s.st.waypoint = None;
        self.st = s.st;
        self.reset();
        out
    }

    /// Whether the test probes can take state `x` and set `j`: a set that
    /// exists and a finite state of the model's length at least.
    fn probe_fits(&self, x: &[f64], j: usize) -> bool {
        j < self.d.n_sets && x.len() >= self.d.nx && x.iter().all(|v| v.is_finite())
    }

    /// Interior-point iterations of the last [`Controller::solve_subproblem`].
    pub fn last_iterations(&self) -> usize {
        self.st.lab.last_iterations
    }

    /// For tests: the direction `p` the next step's reachability test of
    /// terminal set `j` starts from (`c = P_j p` proved `C_j` out of reach
    /// at the last step, by the test's own search or from a solve that
    /// found no plan), if any.
    pub fn separating_direction(&self, j: usize) -> Option<&[f64]> {
        let nx = self.d.nx;
        let at = Areas::at(ControllerSizes::of(self.d));
        let sep = area(self.buf, at.sep).get(j * nx..(j + 1) * nx)?;
        sep.iter().any(|v| *v != 0.0).then_some(sep)
    }

    /// For tests: whether the last [`Controller::solve_subproblem`] stopped
    /// because the subproblem has no feasible point (its duals proved it,
    /// or exploded; see [`crate::ipm::Termination::no_feasible_point`]).
    pub fn last_infeasible(&self) -> bool {
        self.st.lab.last_infeasible
    }

    /// The data of the last subproblem set up (see
    /// [`Controller::solve_subproblem`]).
    pub fn subproblem(&self) -> SubproblemData<'_> {
        let at = Areas::at(ControllerSizes::of(self.d));
        SubproblemData {
            state: area(self.buf, at.x_now),
            previous_input: self.st.has_prev_input.then_some(area(self.buf, at.u_prev)),
            reference: area(self.buf, at.ref_x),
            lower: area(self.buf, at.lo),
            upper: area(self.buf, at.hi),
            solution: area(self.buf, at.u),
            safe_margin: self.settings.safe_margin,
            terminal_margin: self.settings.terminal_margin,
        }
    }
}

#[cfg(feature = "lab")]
/// The data of the last subproblem set up by
/// [`Controller::solve_subproblem`], for rebuilding it elsewhere (the
/// Clarabel reference): minimize the eq. 9 cost from `state` over the
/// inputs within their bounds, subject to the safe-set constraints at
/// x_1..x_N (concave ones exactly, the others by their tangent halfspaces
/// at `reference`), the input rows and the terminal set, each tightened by
/// its margin. Without a previous input the rate term of `u_0` is absent.
#[derive(Debug, Clone, Copy)]
pub struct SubproblemData<'a> {
    /// `x_0`.
    pub state: &'a [f64],
    /// The input applied at the previous step, if any.
    pub previous_input: Option<&'a [f64]>,
    /// The linearization reference `r_0 … r_N`.
    pub reference: &'a [f64],
    /// Lower bounds of `U = (u_0, …, u_{N−1})`.
    pub lower: &'a [f64],
    /// Upper bounds of `U`.
    pub upper: &'a [f64],
    /// The solver's `U`.
    pub solution: &'a [f64],
    /// The safe-set tightening.
    pub safe_margin: f64,
    /// The terminal tightening.
    pub terminal_margin: f64,
}

#[cfg(feature = "lab")]
impl<M: Model> super::Step<'_, '_, M> {
    /// The classic-MPC baseline: one subproblem without a terminal set,
    /// verified over the horizon only.
    #[inline(always)]
    pub(super) fn horizon_only(&mut self, x: &[f64], u_out: &mut [f64]) -> Status {
        let mut iterations = 0;
        if !self.st.lab.fail_solver() {
            self.ws.u.copy_from_slice(self.ws.warm);
            for _ in 0..self.settings.scp_iters.max(1) {
                self.predict_into_ref();
                self.linearize();
                let out = solve_stages!(self, NO_SET, 0.0);
                iterations += out.iterations;
                clamp_inside(self.ws.u, self.ws.lo, self.ws.hi, PLAN_MARGIN);
                if self.ws.u.iter().all(|v| v.is_finite()) && self.verify(x, NO_SET, PLAN_MARGIN) {
                    self.ws.plan.copy_from_slice(self.ws.u);
                    self.ws.plan_x.copy_from_slice(self.ws.cand_x);
                    self.st.has_plan = true;
                    self.st.plan_set = NO_SET;
                    self.st.since_solve = 0;
                    return self.apply(u_out, Status::HorizonOnly { iterations });
                }
                // Another round only helps if it re-linearizes something.
                if !self.st.linearized && !self.model.dims().nonlinear {
                    break;
                }
            }
        }
        self.st.has_plan = false;
        self.best_effort(x, u_out)
    }
}

//! The MPCBF controller (paper eq. 9) and safety filter (eq. 10).
//!
//! Every step:
//! 1. for each terminal set `C_j`, in order of promise, solve the convex
//!    subproblem ([`crate::subproblem`]) by interior point, with obstacles
//!    replaced by tangent halfspaces at a reference trajectory (sequential
//!    convex programming, at most `scp_iters` rounds), warm-started from
//!    the shifted plan; sets that cannot be reached, or cannot beat the best
//!    plan found, are skipped by sound tests. On a route of the island
//!    graph (the routes, `Model::routes`) the costs track the next island and the
//!    sets on the way are tried first;
//! 2. roll every candidate out on the exact model and **verify** it: inputs
//!    in bounds, every safe-set constraint at every predicted state,
//!    `h_j(x_N) ≥ 0`, everything finite;
//! 3. apply the best verified plan, or else the previous verified plan
//!    shifted with `K_j` appended (the construction in the proof of
//!    Theorem 1), or else the local law of a set containing the state, or
//!    else a best-effort input, and say which in the [`Status`].

//!
//! Its rooms: this module holds the API and [`Status`]; `run` the step's
//! outline (`Step::run`); `layout` the workspace; `select` the order and the
//! sound skips of terminal sets; `warm` the warm starts; `scp` the
//! sequential convex rounds; `verify` the check of every plan on the exact
//! model; `fallback` the ladder of Theorem 1's shifted plan, the local law
//! and a best-effort input.

use crate::ipm::{self, Work};
use crate::model::{Dims, Goal, Model, Routes, SafeKind};
use crate::subproblem::{self, max_constraints, shape};
use workspace::{Areas, ControllerSizes};

/// What was applied this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Status {
    /// A new plan was verified and its first input applied.
    Optimal {
        /// The terminal set the plan ends in.
        set: usize,
        /// Interior-point iterations spent this step, over all subproblems.
        iterations: usize,
        /// Whether the plan was verified against the model's tube, so that
        /// safety holds for every disturbance in the declared bound, not
        /// only for the exact model.
        robust: bool,
    },
    /// No new plan verified; the previous verified plan, shifted with the
    /// terminal set's law appended, was verified and applied (Theorem 1).
    Fallback {
        /// Steps since the last successful solve.
        steps_since_solve: usize,
        /// The terminal set the shifted plan ends in.
        set: usize,
        /// Whether the shifted plan was corrected by the tube gain and
        /// verified against the tube (see `Optimal`).
        robust: bool,
    },
    /// No plan, but the state lies in `C_set`: its local law was applied.
    BackupLaw {
        /// The set.
        set: usize,
        /// Whether the set is robustly invariant for the declared
        /// disturbance (see `Optimal`).
        robust: bool,
    },
    /// No verified plan exists (e.g. no set is reachable within the
    /// horizon). A best-effort input that keeps the input bounds and
    /// steers towards the nearest set was applied; safety is not certified.
    NotCertified {
        /// The least `max(0, −h_j(x_N))` over the sets for the best-effort plan.
        terminal_violation: f64,
    },
    /// Only in the lab, with `Switches::terminal_sets` off (the
    /// horizon-only baseline of classic MPC): a plan verified over the
    /// horizon, with no terminal constraint and so no guarantee beyond the
    /// horizon.
    #[cfg(feature = "lab")]
    HorizonOnly {
        /// Interior-point iterations spent this step.
        iterations: usize,
    },
    /// The route follower applied a verified plan of its own instead of
    /// the solver's, which would have broken its bound on the steps to the
    /// goal's island (docs/routing.md, "Arrival"; [`Controller::arrival`]).
    Follower {
        /// The terminal set the applied plan ends in.
        set: usize,
        /// Which plan: the committed one shifted, the launch plan, or the
        /// island's local law.
        action: Follow,
        /// Whether the plan was verified against the model's tube (see
        /// `Optimal`): the follower's plans pass the same check as the
        /// solver's.
        robust: bool,
    },
    /// The state contained NaN or infinity; a bounded fallback input was
    /// applied and the plan was left as it was.
    InvalidState,
}

impl Status {
    /// Whether the applied input is certified safe: a verified plan, its
    /// Theorem 1 shift or a set's local law.
    pub fn is_certified(&self) -> bool {
        matches!(
            self,
            Status::Optimal { .. }
                | Status::Fallback { .. }
                | Status::BackupLaw { .. }
                | Status::Follower { .. }
        )
    }

    /// Whether the certificate holds for every disturbance in the model's
    /// declared bound, not only for the exact model.
    pub fn is_robust(&self) -> bool {
        matches!(
            self,
            Status::Optimal { robust: true, .. }
                | Status::Fallback { robust: true, .. }
                | Status::BackupLaw { robust: true, .. }
                | Status::Follower { robust: true, .. }
        )
    }
}

/// What firmware tunes: iterations, tolerances, margins and regularization;
/// defaults in [`Settings::default`]. The switches that turn a part of
/// MPCBF off to build a baseline or to measure it (terminal sets, the tube,
/// the reachability skips, routes, the follower, SCP refinement) are the
/// lab's (`Switches`, feature `lab`): on a real system they stay on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// The interior-point settings.
    pub solver: ipm::Settings,
    /// Sequential-convex rounds per terminal set, at most. A round whose
    /// plan fails verification is followed by one re-linearized at that
    /// plan. Default 2.
    pub scp_iters: usize,
    /// Safe-set constraints are tightened by this much in the subproblems
    /// so that solutions verify with room to spare. Default 1e-6: a
    /// hundred times the solver's residual tolerance.
    pub safe_margin: f64,
    /// Terminal constraints `h_j ≥ margin` in the subproblems. Default 1e-5.
    pub terminal_margin: f64,
    /// Weight of the input regularization in filter mode, which makes the
    /// inputs after the first well defined. Default 1e-4.
    pub filter_regularization: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            solver: ipm::Settings::default(),
            scp_iters: 2,
            safe_margin: 1e-6,
            terminal_margin: 1e-5,
            filter_regularization: 1e-4,
        }
    }
}

/// Floats of workspace a controller for these dimensions needs: its own
/// areas (the `layout` module) and the solver's.
pub const fn workspace_len(d: Dims) -> usize {
    Areas::len(ControllerSizes::of(d)) + ipm::work_len(shape(d))
}

/// General constraints of one subproblem at most: safe set at x_1..x_N,
/// polytopic rows at u_0..u_{N−1}, and the terminal constraint.
pub const fn n_constraints(d: Dims) -> usize {
    max_constraints(d)
}

/// Which objective a solve uses.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Control,
    Filter,
}

/// An MPCBF controller over a model, with caller-provided storage.
pub struct Controller<'w, M: Model> {
    model: M,
    d: Dims,
    settings: Settings,
    buf: &'w mut [f64],
    st: State,
}

/// What a controller remembers between steps besides its workspace.
#[derive(Debug, Clone, Copy, Default)]
struct State {
    /// The constant of this step's stage costs.
    cost_constant: f64,
    /// Whether `plan_s`, `plan_z`, `plan_zb` belong to the plan.
    has_duals: bool,
    /// Whether some safe-set constraint has a Hessian (`subproblem::curved`).
    curved: bool,
    /// Whether `plan`, `plan_x` hold a verified plan.
    has_plan: bool,
    /// The terminal set the plan ends in.
    plan_set: usize,
    /// Steps since the last plan was solved for (fallbacks in between).
    since_solve: usize,
    /// Whether `u_prev` holds the input applied at the last step.
    has_prev_input: bool,
    /// Whether any safe-set constraint is linearized (then SCP rounds help).
    linearized: bool,
    /// The work of the last step or filter call ([`StepWork`]).
    work: StepWork,
    /// Whether plans are tightened by the model's tube.
    robust: bool,
    /// Whether the subproblems' solves run the model's written-out kernels.
    written: bool,
    /// Whether `sep` was cleared since the controller was built or reset.
    has_sep: bool,
    /// The island this step's stage costs track (`None`: the goal).
    waypoint: Option<usize>,
    /// The island the stage costs tracked when `plan_s`, `plan_z`,
    /// `plan_zb` were kept: duals are warm starts only for the same costs.
    duals_waypoint: Option<usize>,
    /// The route follower's budget and witness.
    follow: follow::FollowState,
    /// The goal the controller is sent to ([`Controller::set_goal`]).
    goal: usize,
    /// Whether the stage costs track the reference in `xref`, `uref`
    /// ([`Controller::set_reference`]) instead of the goal.
    reference: bool,
    /// The warm step's key of this step's cost Hessian (`Step::stage_costs`).
    warm_key: u64,
    /// The lab hooks' state: nothing without the `lab` feature.
    lab: lab::LabState,
}

/// The solver work one step took, for budgets and benchmarks: every
/// subproblem solve counts, including retry rounds, the best-effort solve
/// and the horizon-only baseline's. [`crate::budget()`] bounds both.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StepWork {
    /// Convex subproblems solved.
    pub subproblems: usize,
    /// Interior-point iterations over all of them.
    pub iterations: usize,
    /// Of the subproblems, those the warm step solved (`ipm::warm_step`):
    /// no interior-point iteration.
    pub warm_steps: usize,
}

/// One step's view of a controller: every area of the workspace carved to
/// exactly the length the dimensions give it ([`Step::carve`]), and the
/// plan's flags. Carving at the start of every call lets the compiler see
/// each length, so with compile-time dimensions (generated models) the
/// index checks below fold away and the step path cannot panic.
struct Step<'w, 's, M: Model> {
    model: &'w M,
    settings: Settings,
    /// The controller's areas.
    ws: Areas<'w>,
    /// The solver's scratch memory, a separate object so that handing it
    /// to the solver does not hand over the rest of the view.
    work: &'s mut Work<'w>,
    /// The flags kept between calls, carried through this one.
    st: State,
}

/// Why a controller could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BuildError {
    /// The workspace is smaller than [`workspace_len`].
    WorkspaceTooSmall {
        /// Floats needed.
        needed: usize,
    },
    /// The model has no terminal set or a zero dimension.
    BadDimensions,
    /// The cost has a rate weight `S ≠ 0` but the dimensions say it has
    /// none (`Dims::rate` off), so the solver's state could not carry the
    /// previous input the rate term needs.
    UndeclaredRate,
}

/// Why [`Controller::set_goal`] refused a goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GoalError {
    /// The model has no such goal: its index is not below
    /// [`Model::goals`].
    Unknown,
}

/// Why [`Controller::set_reference`] refused a reference; the controller
/// keeps what it tracked before.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReferenceError {
    /// `x_ref` is not (N + 1)·n long or `u_ref` not N·m.
    WrongLength,
    /// An entry is NaN or infinite.
    NotFinite,
}

/// Builds one subproblem from the controller's fields and solves it, from
/// scratch or from the plan's shifted duals (`warm`). A macro, not a method,
/// because the solver borrows disjoint fields.
macro_rules! solve_stages {
    ($c:ident, $set:expr, $terminal_margin:expr) => {
        solve_stages!($c, $set, $terminal_margin, false)
    };
    ($c:ident, $set:expr, $terminal_margin:expr, $warm:expr) => {{
        let start = $warm.then_some(ipm::Duals {
            s: &*$c.ws.warm_s,
            z: &*$c.ws.warm_z,
            zb: &*$c.ws.warm_zb,
        });
        let out = with_stages!($c, $set, $terminal_margin, |problem, u| {
            ipm::solve(problem, &mut *$c.work, u, &$c.settings.solver, start)
        });
        $c.st.work.subproblems += 1;
        $c.st.work.iterations += out.iterations;
        out
    }};
}

/// Builds one subproblem from the controller's fields and hands it, with
/// the inputs `u`, to `$body`: [`solve_stages!`] solves it by the interior
/// point, the warm step (`controller::warm`) on the last active set.
macro_rules! with_stages {
    ($c:ident, $set:expr, $terminal_margin:expr, |$problem:ident, $u:ident| $body:expr) => {{
        let costs = subproblem::Costs {
            q: &mut *$c.ws.cost_q,
            m: &mut *$c.ws.cost_m,
            r: &mut *$c.ws.cost_r,
            qv: &mut *$c.ws.cost_qv,
            rv: &mut *$c.ws.cost_rv,
            constant: $c.st.cost_constant,
        };
        let mut sp = subproblem::Subproblem {
            model: $c.model,
            d: $c.model.dims(),
            set: $set,
            costs: &costs,
            safe_margin: $c.settings.safe_margin,
            terminal_margin: $terminal_margin,
            lin_a: $c.ws.lin_a,
            lin_b: $c.ws.lin_b,
            tight: if $c.st.robust { &*$c.ws.tight } else { &[] },
            row_tight: match $c.model.tube() {
                Some(t) if $c.st.robust => t.rows,
                _ => &[],
            },
            class: $c.ws.class,
            aff_a: $c.ws.aff_a,
            aff_b: $c.ws.aff_b,
            hess_c: $c.ws.hess_c,
            curved: $c.st.curved,
            g: $c.ws.g,
            grad: $c.ws.v3,
            hess: $c.ws.hess,
            t1: $c.ws.v1,
            t2: $c.ws.v2,
        };
        let dynamics = ipm::Dynamics {
            a: $c.ws.abar,
            b: $c.ws.bbar,
            c: $c.ws.cbar,
            varying: $c.model.dims().nonlinear,
        };
        let $problem = ipm::Problem {
            dynamics,
            stages: &mut sp,
            x0: $c.ws.xi0,
            lo: $c.ws.lo,
            hi: $c.ws.hi,
        };
        let $u = &mut *$c.ws.u;
        $body
    }};
}

// The rooms come after the macro, which they use.
mod fallback;
mod follow;
pub use follow::{ENTRY_MARGIN, Follow, MAX_HOPS};
mod lab;
mod run;
mod scp;
mod select;
mod workspace;
#[cfg(feature = "lab")]
pub use lab::SubproblemData;
#[cfg(feature = "lab")]
pub use lab::Switches;
#[cfg(feature = "lab")]
pub use lab::{WarmFault, WarmStats};
pub use select::REACH_ROUNDS;
mod setup;
mod verify;
pub use verify::PLAN_MARGIN;
mod warm;

impl<'w, M: Model> Controller<'w, M> {
    /// Builds a controller; `buf` must hold [`workspace_len`]`(model.dims())`
    /// floats.
    pub fn new(model: M, buf: &'w mut [f64], settings: Settings) -> Result<Self, BuildError> {
        let d = model.dims();
        if d.nx == 0 || d.nu == 0 || d.horizon == 0 || d.n_sets == 0 {
            return Err(BuildError::BadDimensions);
        }
        if !d.rate && model.cost().s.iter().any(|&v| v != 0.0) {
            return Err(BuildError::UndeclaredRate);
        }
        let needed = workspace_len(d);
        if buf.len() < needed {
            return Err(BuildError::WorkspaceTooSmall { needed });
        }
        let mut c = Controller {
            model,
            d,
            settings,
            buf,
            st: State::default(),
        };
        let mut work = None;
        let Some(mut s) = c.view(&mut work) else {
            return Err(BuildError::WorkspaceTooSmall { needed });
        };
        s.st.linearized = (0..d.n_safe).any(|i| s.model.safe_kind(i) != SafeKind::Concave);
        s.st.robust = s.st.lab.switches().robust && s.model.tube().is_some_and(|t| tube_fits(t, d));
        let w = &mut s.ws;
        subproblem::classify(s.model, w.class, w.aff_a, w.aff_b, w.hess_c, w.v1, w.g);
        s.st.curved = subproblem::curved(w.class);
        // A workspace used before holds another controller's factors.
        w.warm_cache.fill(0.0);
        s.precompute();
        s.st.written = !d.nonlinear
            && <M::Kernels as ipm::Kernels>::WRITTEN
            && <M::Kernels as ipm::Kernels>::matches(s.ws.abar, s.ws.bbar, s.ws.cbar);
        let st = s.st;
        c.st = st;
        Ok(c)
    }

    /// The workspace carved for one call (see [`Step`]); `None` only if
    /// the workspace is too short, which [`Controller::new`] rules out.
    #[inline(always)]
    fn view<'a>(&'a mut self, work: &'a mut Option<Work<'a>>) -> Option<Step<'a, 'a, M>> {
        // The dimensions come from the model, not from the copy kept at
        // construction: a generated model's are compile-time constants,
        // which is what lets the index checks fold. A model whose dimensions
        // changed since gets no view.
        let d = self.model.dims();
        if d != self.d {
            return None;
        }
        Step::carve(&self.model, d, self.settings, &mut *self.buf, self.st, work)
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Forgets the plan and the previous input.
    pub fn reset(&mut self) {
        self.st.has_plan = false;
        self.st.has_duals = false;
        self.st.has_prev_input = false;
        self.st.since_solve = 0;
        self.st.has_sep = false;
        self.st.follow = follow::FollowState::default();
    }

    /// The current verified plan: predicted states `x_0..x_N` (row per
    /// state, flattened), inputs `u_0..u_{N−1}`, and the terminal set.
    pub fn plan(&self) -> Option<Plan<'_>> {
        let at = Areas::at(ControllerSizes::of(self.d));
        self.st.has_plan.then_some(Plan {
            states: area(self.buf, at.plan_x),
            inputs: area(self.buf, at.plan),
            set: self.st.plan_set,
            waypoint: self.st.waypoint,
        })
    }

    /// One control step of the MPCBF controller (eq. 9): writes the input to
    /// apply into `u_out` and says where it came from.
    pub fn step(&mut self, x: &[f64], u_out: &mut [f64]) -> Status {
        self.call(x, None, u_out)
    }

    /// One step of the MPCBF safety filter (eq. 10): the input closest to
    /// `u_ref` whose plan is verified safe.
    pub fn filter(&mut self, x: &[f64], u_ref: &[f64], u_out: &mut [f64]) -> Status {
        self.call(x, Some(u_ref), u_out)
    }

    #[inline(always)]
    fn call(&mut self, x: &[f64], u_ref: Option<&[f64]>, u_out: &mut [f64]) -> Status {
        let mut work = None;
        let Some(mut s) = self.view(&mut work) else {
            // Unreachable (the workspace was checked when the controller
            // was built), but an answer all the same: the middle of the
            // input box.
            let (lo, hi) = (self.model.u_lower(), self.model.u_upper());
            for ((u, l), h) in u_out.iter_mut().zip(lo).zip(hi) {
                *u = 0.5 * (l + h);
            }
            return Status::InvalidState;
        };
        s.st.work = StepWork::default();
        let status = s.run(x, u_ref, u_out);
        self.st = s.st;
        status
    }

    /// The solver work of the last call, which the C API's step info
    /// reports (the lab's `last_work` in Rust).
    pub(crate) fn work(&self) -> StepWork {
        self.st.work
    }

    /// The island the last step's stage costs tracked on its route to the
    /// goal (`None`: the goal itself; see the routes, `Model::routes`).
    pub fn waypoint(&self) -> Option<usize> {
        self.st.waypoint
    }

    /// Sends the controller to another goal: from the next step its routes,
    /// its arrival bounds and, in the goal's island, its stage costs serve
    /// `goal`. Safety is unchanged (the terminal sets and verification do
    /// not depend on the goal), and so is the plan, which stays the
    /// Theorem 1 fallback. The follower's witness is dropped: the arrival
    /// bound toward the new goal starts again from the island the state is
    /// in. A goal the model does not have is refused and nothing changes.
    pub fn set_goal(&mut self, goal: Goal) -> Result<(), GoalError> {
        if goal.0 >= self.model.goals() || self.model.goal(goal.0).is_none() {
            return Err(GoalError::Unknown);
        }
        if goal.0 != self.st.goal {
            self.st.goal = goal.0;
            self.st.follow = follow::FollowState::default();
            self.st.has_duals = false;
        }
        Ok(())
    }

    /// The goal the controller is sent to (`Goal(0)`, the spec's, unless
    /// [`Controller::set_goal`] changed it).
    pub fn goal(&self) -> Goal {
        Goal(self.st.goal)
    }

    /// Replaces the stage costs' targets over the horizon with a reference:
    /// stage `k` tracks `x_ref[k·n..(k+1)·n]` (`k = 0 … N`, so `x_ref` is
    /// (N + 1)·n long) and `u_ref[k·m..(k+1)·m]` (`k < N`, N·m long).
    /// Call it before each step to move the reference along. The
    /// reference may leave the equilibrium manifold and cross obstacles:
    /// every plan must still end in a certified set and pass verification,
    /// so the state follows it only as far as safety allows. While a
    /// reference is set the controller does not route toward a goal and
    /// [`Controller::arrival`] proves nothing: arrival bounds are for
    /// fixed-point goals. A reference of the wrong length or with a
    /// non-finite entry is refused and the last one (or the goal) stays.
    pub fn set_reference(&mut self, x_ref: &[f64], u_ref: &[f64]) -> Result<(), ReferenceError> {
        let (nx, nu, n) = (self.d.nx, self.d.nu, self.d.horizon);
        if x_ref.len() != (n + 1) * nx || u_ref.len() != n * nu {
            return Err(ReferenceError::WrongLength);
        }
        if !x_ref.iter().chain(u_ref).all(|v| v.is_finite()) {
            return Err(ReferenceError::NotFinite);
        }
        let at = Areas::at(ControllerSizes::of(self.d));
        for (range, src) in [(at.xref, x_ref), (at.uref, u_ref)] {
            let dst = self.buf.get_mut(range).unwrap_or(&mut []);
            for (o, v) in dst.iter_mut().zip(src) {
                *o = *v;
            }
        }
        if !self.st.reference {
            self.st.reference = true;
            self.st.follow = follow::FollowState::default();
            self.st.has_duals = false;
        }
        Ok(())
    }

    /// Goes back to the goal after [`Controller::set_reference`].
    pub fn clear_reference(&mut self) {
        if self.st.reference {
            self.st.reference = false;
            self.st.has_duals = false;
        }
    }

    /// The reference the stage costs track, `(x_ref, u_ref)`, if one is set.
    pub fn reference(&self) -> Option<(&[f64], &[f64])> {
        let at = Areas::at(ControllerSizes::of(self.d));
        self.st
            .reference
            .then(|| (area(self.buf, at.xref), area(self.buf, at.uref)))
    }

    /// The route follower's bound after the last step: the state reaches
    /// the goal within this many more steps on the nominal model, that is
    /// the ball of the spec's `goal_tolerance` about it (or the goal's
    /// island, when its law has no count into the ball; docs/routing.md,
    /// "Arrival"). `None` when nothing is proven: no follower data, no
    /// island with a bound reached yet, or already arrived.
    pub fn arrival(&self) -> Option<usize> {
        (self.st.follow.witness != follow::Witness::None).then_some(self.st.follow.budget)
    }
}

impl<'w, M: Model> Step<'w, '_, M> {
    /// The routes toward the goal the controller is sent to
    /// ([`Controller::set_goal`]).
    #[inline(always)]
    fn routes(&self) -> Option<Routes<'w>> {
        let model: &'w M = self.model;
        if self.st.goal == 0 {
            model.routes()
        } else {
            model.goal(self.st.goal)?.routes
        }
    }
}

/// An area of the workspace, or empty.
fn area(buf: &[f64], range: core::ops::Range<usize>) -> &[f64] {
    buf.get(range).unwrap_or(&[])
}

/// A verified plan, for plotting and inspection.
#[derive(Debug, Clone, Copy)]
pub struct Plan<'a> {
    /// `x_0, …, x_N`, each `nx` long, concatenated.
    pub states: &'a [f64],
    /// `u_0, …, u_{N−1}`, each `nu` long, concatenated.
    pub inputs: &'a [f64],
    /// The terminal set `x_N` lies in (`usize::MAX` for a horizon-only plan).
    pub set: usize,
    /// The island the plan's costs tracked on its route to the goal's
    /// island (`None`: the goal; see the routes, `Model::routes`).
    pub waypoint: Option<usize>,
}

/// Clamps every entry of `u` into its bounds, `lo`/`hi` repeating when they
/// are shorter (one stage's bounds for a whole plan); NaN becomes the
/// middle of the box. `max`/`min` rather than `f64::clamp`, which panics on
/// bounds it cannot order.
#[inline(always)]
fn clamp(u: &mut [f64], lo: &[f64], hi: &[f64]) {
    clamp_inside(u, lo, hi, verify::INHERITED);
}

/// [`clamp`] into the box with `margin` kept from both ends
/// ([`verify::inner`]), where a plan with that margin must lie.
#[inline(always)]
fn clamp_inside(u: &mut [f64], lo: &[f64], hi: &[f64], margin: f64) {
    let (nl, nh) = (lo.len().max(1), hi.len().max(1));
    for (i, u) in u.iter_mut().enumerate() {
        let (Some(&l), Some(&h)) = (lo.get(i % nl), hi.get(i % nh)) else {
            continue;
        };
        let (l, h) = verify::inner(l, h, margin);
        *u = if u.is_nan() {
            0.5 * (l + h)
        } else {
            u.max(l).min(h)
        };
    }
}

/// Whether a tube's tables have the lengths the dimensions give them. A
/// tube that does not fit is ignored: the controller is then nominal and
/// its statuses say so.
fn tube_fits(t: crate::model::Tube<'_>, d: Dims) -> bool {
    let (nx, nu, n) = (d.nx, d.nu, d.horizon);
    t.gain.len() == nu * nx
        && t.state.len() == (n + 1) * nx
        && t.safe.len() == (n + 1) * d.n_safe
        && t.inputs.len() == n * nu
        && t.rows.len() == n * d.n_rows
}

/// The trace of an n × n matrix.
#[inline(always)]
fn trace(m: &[f64], n: usize) -> f64 {
    m.iter().step_by(n + 1).take(n).sum()
}

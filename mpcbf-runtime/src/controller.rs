//! The MPCBF controller (paper eq. 9) and safety filter (eq. 10).
//!
//! Every step:
//! 1. for each terminal set `C_j`, in order of promise, solve the convex
//!    subproblem ([`crate::stages`]) by interior point, with obstacles
//!    replaced by tangent halfspaces at a reference trajectory (sequential
//!    convex programming, at most `scp_iters` rounds), warm-started from
//!    the shifted plan; sets that cannot be reached, or cannot beat the best
//!    plan found, are skipped by sound tests;
//! 2. roll every candidate out on the exact model and **verify** it: inputs
//!    in bounds, every safe-set constraint at every predicted state,
//!    `h_j(x_N) ≥ 0`, everything finite;
//! 3. apply the best verified plan, or else the previous verified plan
//!    shifted with `K_j` appended (the construction in the proof of
//!    Theorem 1), or else the local law of a set containing the state, or
//!    else a best-effort input, and say which in the [`Status`].

use crate::dense::{dot, matvec};
use crate::ipm::{self, Dynamics, Shape, Work, cut};
use crate::model::{Dims, Model, SafeKind, backup_input};
use crate::stages::{self, Costs, NO_SET, max_constraints, stage_offset};

/// What was applied this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Status {
    /// A new plan was verified and its first input applied.
    Optimal {
        /// The terminal set the plan ends in.
        set: usize,
        /// Interior-point iterations spent this step, over all subproblems.
        iterations: usize,
    },
    /// No new plan verified; the previous verified plan, shifted with the
    /// terminal set's law appended, was verified and applied (Theorem 1).
    Fallback {
        /// Steps since the last successful solve.
        steps_since_solve: usize,
        /// The terminal set the shifted plan ends in.
        set: usize,
    },
    /// No plan, but the state lies in `C_set`: its local law was applied.
    BackupLaw {
        /// The set.
        set: usize,
    },
    /// No verified plan exists (e.g. no set is reachable within the
    /// horizon). A best-effort input that keeps the input bounds and
    /// steers towards the nearest set was applied; safety is not certified.
    NotCertified {
        /// The least `max(0, −h_j(x_N))` over the sets for the best-effort plan.
        terminal_violation: f64,
    },
    /// Only with [`Settings::terminal_sets`] off (the horizon-only
    /// baseline of classic MPC): a plan verified over the horizon, with no
    /// terminal constraint and so no guarantee beyond the horizon.
    HorizonOnly {
        /// Interior-point iterations spent this step.
        iterations: usize,
    },
    /// The state contained NaN or infinity; a bounded fallback input was
    /// applied and the plan was left as it was.
    InvalidState,
}

/// Controller settings; defaults in [`Settings::default`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// The interior-point settings.
    pub solver: ipm::Settings,
    /// Sequential-convex rounds per terminal set, at most. A round whose
    /// plan fails verification is followed by one re-linearized at that
    /// plan. Default 2.
    pub scp_iters: usize,
    /// Whether a round whose plan verified is also followed by another
    /// (re-linearized at the plan, while rounds are left and a linearized
    /// constraint is active). Default `false`: the next control step
    /// re-linearizes at the shifted plan anyway (a real-time iteration), so
    /// the extra round buys little. Measured on the specs' closed loops
    /// (docs/runtime.md): turning it on changed the costs by at most 0.6 %
    /// and took 21 % more iterations on linear2d, 94 % more on the double
    /// integrator.
    pub scp_refine: bool,
    /// Safe-set constraints are tightened by this much in the subproblems
    /// so that solutions verify with room to spare. Default 1e-6: a
    /// hundred times the solver's residual tolerance.
    pub safe_margin: f64,
    /// Terminal constraints `h_j ≥ margin` in the subproblems. Default 1e-5.
    pub terminal_margin: f64,
    /// Weight of the input regularization in filter mode, which makes the
    /// inputs after the first well defined. Default 1e-4.
    pub filter_regularization: f64,
    /// Whether the last predicted state must lie in a terminal set. Default
    /// `true`. Turning it off gives classic MPC, the baseline the MPCBF
    /// paper compares against: plans are verified over the horizon only,
    /// steps report [`Status::HorizonOnly`], and nothing is guaranteed
    /// beyond the horizon. Never turn it off on a real system.
    pub terminal_sets: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            solver: ipm::Settings::default(),
            scp_iters: 2,
            scp_refine: false,
            safe_margin: 1e-6,
            terminal_margin: 1e-5,
            filter_regularization: 1e-4,
            terminal_sets: true,
        }
    }
}

/// The solver's problem shape for a model: the state carries the previous
/// input (see [`crate::stages`]).
const fn shape(d: Dims) -> Shape {
    Shape {
        nx: d.nx + d.nu,
        nu: d.nu,
        n: d.horizon,
        p: max_constraints(d),
        na: d.nx,
    }
}

/// Floats of workspace a controller for these dimensions needs.
pub const fn workspace_len(d: Dims) -> usize {
    let nu_t = d.horizon * d.nu;
    let nxi = d.nx + d.nu;
    let nx1 = (d.horizon + 1) * d.nx;
    nxi * nxi + nxi * d.nu + 2 * nxi // augmented dynamics, ξ_0
        + 3 * nxi * nxi + 2 * nxi * d.nu + 2 * d.nu * d.nu + 3 * nxi + nu_t // stage costs
        + d.nx * nu_t + d.nx // F_N, e_N
        + 7 * nu_t // u, warm, best, plan, cand, lo, hi
        + 4 * nx1 // plan_x, cand_x, best_x, ref_x
        + d.horizon * d.n_safe * (d.nx + 1) // tangent halfspaces
        + d.n_safe * (2 + d.nx + d.nx * d.nx) // constraint classes and data
        + 2 * (2 * max_constraints(d) + 2 * nu_t) // the plan's slacks and duals, shifted
        + d.n_safe + d.nx * d.nx + 5 * d.nx + 2 * d.nu // scratch
        + ipm::work_len(shape(d))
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
    /// Where the areas [`Controller::plan`] and [`Controller::subproblem`]
    /// show lie in `buf`.
    spans: Spans,
}

/// What a controller remembers between steps besides its workspace.
#[derive(Debug, Clone, Copy, Default)]
struct State {
    /// The constant of this step's stage costs.
    cost_constant: f64,
    /// Whether `plan_s`, `plan_z`, `plan_zb` belong to the plan.
    has_duals: bool,
    /// Whether `plan`, `plan_x` hold a verified plan.
    has_plan: bool,
    /// The terminal set the plan ends in.
    plan_set: usize,
    /// Steps since the last plan was solved for (fallbacks in between).
    since_solve: usize,
    /// Whether `u_prev` holds the input applied at the last step.
    has_prev_input: bool,
    /// Fault injection: every solve fails.
    fail_solver: bool,
    /// Whether any safe-set constraint is linearized (then SCP rounds help).
    linearized: bool,
    /// Interior-point iterations of the last `solve_subproblem`.
    last_iterations: usize,
}

/// Offsets and lengths of the areas the inspection methods return.
#[derive(Debug, Clone, Copy, Default)]
struct Spans {
    plan: (usize, usize),
    plan_x: (usize, usize),
    x_now: (usize, usize),
    u_prev: (usize, usize),
    ref_x: (usize, usize),
    lo: (usize, usize),
    hi: (usize, usize),
    u: (usize, usize),
}

/// `buf[at .. at + len]`, or empty.
fn area(buf: &[f64], (at, len): (usize, usize)) -> &[f64] {
    buf.get(at..at.saturating_add(len)).unwrap_or(&[])
}

/// One step's view of a controller: every area of the workspace carved to
/// exactly the length the dimensions give it ([`Step::carve`]), and the
/// plan's flags. Carving at the start of every call lets the compiler see
/// each length, so with compile-time dimensions (generated models) the
/// index checks below fold away and the step path cannot panic.
struct Step<'w, 's, M: Model> {
    model: &'w M,
    settings: Settings,
    // The augmented dynamics ξ⁺ = Ā ξ + B̄ u + c̄ and the initial ξ_0.
    abar: &'w mut [f64],
    bbar: &'w mut [f64],
    cbar: &'w mut [f64],
    xi0: &'w mut [f64],
    // Stage costs of the current step.
    cost_q: &'w mut [f64],
    cost_m: &'w mut [f64],
    cost_r: &'w mut [f64],
    cost_qv: &'w mut [f64],
    cost_rv: &'w mut [f64],
    /// `F_N`: x_N = F_N U + e_N (nx × N·nu), for the reachability test.
    f_n: &'w mut [f64],
    e_n: &'w mut [f64],
    // Plans.
    u: &'w mut [f64],
    warm: &'w mut [f64],
    best: &'w mut [f64],
    plan: &'w mut [f64],
    cand: &'w mut [f64],
    lo: &'w mut [f64],
    hi: &'w mut [f64],
    plan_x: &'w mut [f64],
    cand_x: &'w mut [f64],
    best_x: &'w mut [f64],
    ref_x: &'w mut [f64],
    lin_a: &'w mut [f64],
    lin_b: &'w mut [f64],
    class: &'w mut [f64],
    aff_a: &'w mut [f64],
    aff_b: &'w mut [f64],
    hess_c: &'w mut [f64],
    /// The slacks, duals and bound duals of the solve that made the plan
    /// (see [`ipm::Duals`]), and the same shifted one stage for the next
    /// step's warm start.
    plan_s: &'w mut [f64],
    plan_z: &'w mut [f64],
    plan_zb: &'w mut [f64],
    warm_s: &'w mut [f64],
    warm_z: &'w mut [f64],
    warm_zb: &'w mut [f64],
    // Scratch.
    g: &'w mut [f64],
    hess: &'w mut [f64],
    v1: &'w mut [f64],
    v2: &'w mut [f64],
    v3: &'w mut [f64],
    v4: &'w mut [f64],
    x_now: &'w mut [f64],
    u_prev: &'w mut [f64],
    u_tmp: &'w mut [f64],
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
            s: &*$c.warm_s,
            z: &*$c.warm_z,
            zb: &*$c.warm_zb,
        });
        let costs = Costs {
            q: &mut *$c.cost_q,
            m: &mut *$c.cost_m,
            r: &mut *$c.cost_r,
            qv: &mut *$c.cost_qv,
            rv: &mut *$c.cost_rv,
            constant: $c.st.cost_constant,
        };
        let mut sp = stages::Subproblem {
            model: $c.model,
            d: $c.model.dims(),
            set: $set,
            costs: &costs,
            safe_margin: $c.settings.safe_margin,
            terminal_margin: $terminal_margin,
            lin_a: $c.lin_a,
            lin_b: $c.lin_b,
            class: $c.class,
            aff_a: $c.aff_a,
            aff_b: $c.aff_b,
            hess_c: $c.hess_c,
            g: $c.g,
            grad: $c.v3,
            hess: $c.hess,
            t1: $c.v1,
            t2: $c.v2,
        };
        let dynamics = Dynamics {
            a: $c.abar,
            b: $c.bbar,
            c: $c.cbar,
        };
        ipm::solve(
            &dynamics,
            &mut sp,
            $c.xi0,
            $c.lo,
            $c.hi,
            &mut *$c.work,
            $c.u,
            &$c.settings.solver,
            start,
        )
    }};
}

impl<'w, M: Model> Controller<'w, M> {
    /// Builds a controller; `buf` must hold [`workspace_len`]`(model.dims())`
    /// floats.
    pub fn new(model: M, buf: &'w mut [f64], settings: Settings) -> Result<Self, BuildError> {
        let d = model.dims();
        if d.nx == 0 || d.nu == 0 || d.horizon == 0 || d.n_sets == 0 {
            return Err(BuildError::BadDimensions);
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
            spans: Spans::default(),
        };
        let whole = c.buf.as_ptr();
        let mut work = None;
        let Some(mut s) = c.view(&mut work) else {
            return Err(BuildError::WorkspaceTooSmall { needed });
        };
        s.st.linearized = (0..d.n_safe).any(|i| s.model.safe_kind(i) != SafeKind::Concave);
        stages::classify(s.model, s.class, s.aff_a, s.aff_b, s.hess_c, s.v1, s.g);
        s.precompute();
        // Offsets from addresses: no pointer is dereferenced.
        let at = |part: &[f64]| {
            let off =
                (part.as_ptr() as usize).wrapping_sub(whole as usize) / core::mem::size_of::<f64>();
            (off, part.len())
        };
        let spans = Spans {
            plan: at(s.plan),
            plan_x: at(s.plan_x),
            x_now: at(s.x_now),
            u_prev: at(s.u_prev),
            ref_x: at(s.ref_x),
            lo: at(s.lo),
            hi: at(s.hi),
            u: at(s.u),
        };
        let st = s.st;
        c.st = st;
        c.spans = spans;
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
    }

    /// The current verified plan: predicted states `x_0..x_N` (row per
    /// state, flattened), inputs `u_0..u_{N−1}`, and the terminal set.
    pub fn plan(&self) -> Option<Plan<'_>> {
        self.st.has_plan.then_some(Plan {
            states: area(self.buf, self.spans.plan_x),
            inputs: area(self.buf, self.spans.plan),
            set: self.st.plan_set,
        })
    }

    /// Makes every subproblem solve fail, to exercise the fallback path in
    /// tests and fault-injection runs.
    pub fn inject_solver_failure(&mut self, on: bool) {
        self.st.fail_solver = on;
    }

    /// Fault injection: overwrites the stored plan (its inputs and predicted
    /// states, the source of the next warm start and of the Theorem 1
    /// fallback) with `value`, as a memory fault would. The next step must
    /// notice: the corrupted plan fails verification and is never applied.
    pub fn inject_plan_corruption(&mut self, value: f64) {
        let mut work = None;
        if let Some(s) = self.view(&mut work) {
            s.plan.fill(value);
            s.plan_x.fill(value);
        }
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
        let status = s.run(x, u_ref, u_out);
        self.st = s.st;
        status
    }

    /// For tests and benchmarks: sets up the convex subproblem of terminal
    /// set `j` from state `x` exactly as the first SCP round of
    /// [`Controller::step`] does (same warm start, same linearization),
    /// solves it once without verification, and returns its objective (the
    /// eq. 9 cost of the solution) if the solver converged.
    /// [`Controller::subproblem`] then exposes its data.
    pub fn solve_subproblem(&mut self, x: &[f64], j: usize) -> Option<f64> {
        if j >= self.d.n_sets || x.len() < self.d.nx || x.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let mut work = None;
        let mut s = self.view(&mut work)?;
        s.begin(x, Mode::Control, None);
        s.u.copy_from_slice(s.warm);
        s.predict_into_ref();
        s.linearize();
        let out = solve_stages!(s, j, s.settings.terminal_margin);
        s.st.last_iterations = out.iterations;
        self.st = s.st;
        out.converged.then_some(out.objective)
    }

    /// Interior-point iterations of the last [`Controller::solve_subproblem`].
    pub fn last_iterations(&self) -> usize {
        self.st.last_iterations
    }

    /// The data of the last subproblem set up (see
    /// [`Controller::solve_subproblem`]).
    pub fn subproblem(&self) -> Subproblem<'_> {
        Subproblem {
            state: area(self.buf, self.spans.x_now),
            previous_input: self
                .st
                .has_prev_input
                .then_some(area(self.buf, self.spans.u_prev)),
            reference: area(self.buf, self.spans.ref_x),
            lower: area(self.buf, self.spans.lo),
            upper: area(self.buf, self.spans.hi),
            solution: area(self.buf, self.spans.u),
            safe_margin: self.settings.safe_margin,
            terminal_margin: self.settings.terminal_margin,
        }
    }
}

impl<'w, 's, M: Model> Step<'w, 's, M> {
    /// Carves `buf` into the areas (the layout [`workspace_len`] counts).
    #[inline(always)]
    fn carve(
        model: &'w M,
        d: Dims,
        settings: Settings,
        buf: &'w mut [f64],
        st: State,
        work: &'s mut Option<Work<'w>>,
    ) -> Option<Self> {
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nu_t = n * nu;
        let nxi = nx + nu;
        let nx1 = (n + 1) * nx;
        let mut b = buf;
        Some(Step {
            model,
            settings,
            abar: cut(&mut b, nxi * nxi)?,
            bbar: cut(&mut b, nxi * nu)?,
            cbar: cut(&mut b, nxi)?,
            xi0: cut(&mut b, nxi)?,
            cost_q: cut(&mut b, 3 * nxi * nxi)?,
            cost_m: cut(&mut b, 2 * nxi * nu)?,
            cost_r: cut(&mut b, 2 * nu * nu)?,
            cost_qv: cut(&mut b, 3 * nxi)?,
            cost_rv: cut(&mut b, nu_t)?,
            f_n: cut(&mut b, nx * nu_t)?,
            e_n: cut(&mut b, nx)?,
            u: cut(&mut b, nu_t)?,
            warm: cut(&mut b, nu_t)?,
            best: cut(&mut b, nu_t)?,
            plan: cut(&mut b, nu_t)?,
            cand: cut(&mut b, nu_t)?,
            lo: cut(&mut b, nu_t)?,
            hi: cut(&mut b, nu_t)?,
            plan_x: cut(&mut b, nx1)?,
            cand_x: cut(&mut b, nx1)?,
            best_x: cut(&mut b, nx1)?,
            ref_x: cut(&mut b, nx1)?,
            lin_a: cut(&mut b, n * d.n_safe * nx)?,
            lin_b: cut(&mut b, n * d.n_safe)?,
            class: cut(&mut b, d.n_safe)?,
            aff_a: cut(&mut b, d.n_safe * nx)?,
            aff_b: cut(&mut b, d.n_safe)?,
            hess_c: cut(&mut b, d.n_safe * nx * nx)?,
            plan_s: cut(&mut b, max_constraints(d))?,
            plan_z: cut(&mut b, max_constraints(d))?,
            plan_zb: cut(&mut b, 2 * nu_t)?,
            warm_s: cut(&mut b, max_constraints(d))?,
            warm_z: cut(&mut b, max_constraints(d))?,
            warm_zb: cut(&mut b, 2 * nu_t)?,
            g: cut(&mut b, d.n_safe)?,
            hess: cut(&mut b, nx * nx)?,
            v1: cut(&mut b, nx)?,
            v2: cut(&mut b, nx)?,
            v3: cut(&mut b, nx)?,
            v4: cut(&mut b, nx)?,
            x_now: cut(&mut b, nx)?,
            u_prev: cut(&mut b, nu)?,
            u_tmp: cut(&mut b, nu)?,
            work: work.insert(Work::new(b, shape(d))?),
            st,
        })
    }

    #[inline(always)]
    fn precompute(&mut self) {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nxi = nx + nu;
        let nu_t = n * nu;
        let (a, b, c) = (self.model.a(), self.model.b(), self.model.c());
        // ξ = (x, u_prev): x⁺ = A x + B u + c, u_prev⁺ = u.
        self.abar.fill(0.0);
        self.bbar.fill(0.0);
        self.cbar.fill(0.0);
        for i in 0..nx {
            for j in 0..nx {
                self.abar[i * nxi + j] = a[i * nx + j];
            }
            for j in 0..nu {
                self.bbar[i * nu + j] = b[i * nu + j];
            }
            self.cbar[i] = c[i];
        }
        for j in 0..nu {
            self.bbar[(nx + j) * nu + j] = 1.0;
        }
        // F_N's block k is A^{N−1−k} B, built from the last block back.
        for k in (0..n).rev() {
            for i in 0..nx {
                for j in 0..nu {
                    let v = if k == n - 1 {
                        b[i * nu + j]
                    } else {
                        let mut v = 0.0;
                        for l in 0..nx {
                            v += a[i * nx + l] * self.f_n[l * nu_t + (k + 1) * nu + j];
                        }
                        v
                    };
                    self.f_n[i * nu_t + k * nu + j] = v;
                }
            }
        }
        let (lo, hi) = (self.model.u_lower(), self.model.u_upper());
        for k in 0..n {
            for i in 0..nu {
                self.lo[k * nu + i] = lo[i];
                self.hi[k * nu + i] = hi[i];
            }
        }
    }

    /// What every solve of a step shares: the state, the free response, the
    /// warm start and the stage costs.
    #[inline(always)]
    fn begin(&mut self, x: &[f64], mode: Mode, u_ref: Option<&[f64]>) {
        let d = self.model.dims();
        let (nx, nu) = (d.nx, d.nu);
        self.x_now.copy_from_slice(&x[..nx]);
        self.xi0[..nx].copy_from_slice(&x[..nx]);
        for i in 0..nu {
            self.xi0[nx + i] = if self.st.has_prev_input {
                self.u_prev[i]
            } else {
                0.0
            };
        }
        // Free response e_N (U = 0) from x.
        self.v1.copy_from_slice(&x[..nx]);
        self.u_tmp.fill(0.0);
        for _ in 0..d.horizon {
            self.model.step(self.v1, self.u_tmp, self.v2);
            self.v1.copy_from_slice(self.v2);
        }
        self.e_n.copy_from_slice(self.v1);
        self.warm_start(x);
        self.stage_costs(mode, u_ref);
    }

    /// Fills the stage costs (see [`crate::stages`]) for the mode.
    #[inline(always)]
    fn stage_costs(&mut self, mode: Mode, u_ref: Option<&[f64]>) {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nxi = nx + nu;
        let (q2, m1, r1) = (nxi * nxi, nxi * nu, nu * nu);
        self.cost_q.fill(0.0);
        self.cost_m.fill(0.0);
        self.cost_r.fill(0.0);
        self.cost_qv.fill(0.0);
        self.cost_rv.fill(0.0);
        // A tiny ridge keeps R̃ positive definite when R = S = 0.
        let ridge = 1e-9;
        match mode {
            Mode::Control => {
                let cost = self.model.cost();
                let prev = if self.st.has_prev_input { 1.0 } else { 0.0 };
                // The rate term (u_k − u_{k−1})ᵀS(u_k − u_{k−1}) in ξ = (x, u_{k−1}):
                // 2S on the u_{k−1} block, −2S coupling it to u_k, 2S on u_k.
                // Stage 0 has it only when the previous input is known.
                for (t, w) in [(0, prev), (1, 1.0)] {
                    for i in 0..nu {
                        for j in 0..nu {
                            let s2 = 2.0 * cost.s[i * nu + j] * w;
                            self.cost_q[t * q2 + (nx + i) * nxi + nx + j] = s2;
                            self.cost_m[t * m1 + (nx + i) * nu + j] = -s2;
                            self.cost_r[t * r1 + i * nu + j] = 2.0 * cost.r[i * nu + j] + s2;
                        }
                        self.cost_r[t * r1 + i * nu + i] += ridge;
                    }
                }
                // (x − goal)ᵀW(x − goal): Q at the middle stages, P at N.
                let mut constant = 0.0;
                for (t, w, times) in [(1, cost.q, (n - 1) as f64), (2, cost.p, 1.0)] {
                    matvec(w, nx, nx, cost.goal, self.v1);
                    for i in 0..nx {
                        for j in 0..nx {
                            self.cost_q[t * q2 + i * nxi + j] = 2.0 * w[i * nx + j];
                        }
                        self.cost_qv[t * nxi + i] = -2.0 * self.v1[i];
                    }
                    constant += times * dot(cost.goal, self.v1);
                }
                // (u − u_goal)ᵀR(u − u_goal) at every input stage.
                for i in 0..nu {
                    let mut v = 0.0;
                    for j in 0..nu {
                        v += cost.r[i * nu + j] * cost.goal_input[j];
                    }
                    for k in 0..n {
                        self.cost_rv[k * nu + i] = -2.0 * v;
                    }
                    constant += n as f64 * cost.goal_input[i] * v;
                }
                self.st.cost_constant = constant;
            }
            Mode::Filter => {
                // ‖u_0 − u_ref‖² + ε‖U − U_warm‖².
                let eps = self.settings.filter_regularization;
                let mut constant = 0.0;
                for i in 0..nu {
                    self.cost_r[i * nu + i] = 2.0 + 2.0 * eps + ridge;
                    self.cost_r[r1 + i * nu + i] = 2.0 * eps + ridge;
                }
                for k in 0..n * nu {
                    self.cost_rv[k] = -2.0 * eps * self.warm[k];
                    constant += eps * self.warm[k] * self.warm[k];
                }
                if let Some(r) = u_ref {
                    for i in 0..nu {
                        self.cost_rv[i] -= 2.0 * r[i];
                        constant += r[i] * r[i];
                    }
                }
                self.st.cost_constant = constant;
            }
        }
    }

    #[inline(always)]
    fn run(&mut self, x: &[f64], u_ref: Option<&[f64]>, u_out: &mut [f64]) -> Status {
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
        self.begin(x, mode, u_ref);
        if !self.settings.terminal_sets {
            return self.horizon_only(x, u_out);
        }

        let mut found: Option<(usize, f64)> = None;
        let mut iterations = 0;
        if !self.st.fail_solver {
            for rank in 0..d.n_sets {
                let j = self.set_by_rank(rank);
                if !self.reachable(j) {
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
                let (candidate, its) = self.solve_set(j, x);
                iterations += its;
                if let Some(obj) = candidate {
                    if found.is_none_or(|(_, best)| obj < best) {
                        found = Some((j, obj));
                        self.best.copy_from_slice(self.cand);
                        self.best_x.copy_from_slice(self.cand_x);
                        // The work still holds the solve of this candidate
                        // (a verified round ends the set's rounds); only a
                        // step that finds a plan gets here, so these always
                        // belong to the plan that will be stored.
                        self.keep_duals();
                    }
                }
            }
        }
        if let Some((j, _)) = found {
            self.plan.copy_from_slice(self.best);
            self.plan_x.copy_from_slice(self.best_x);
            self.st.has_plan = true;
            self.st.plan_set = j;
            self.st.since_solve = 0;
            return self.apply(u_out, Status::Optimal { set: j, iterations });
        }
        self.fallback(x, u_out)
    }

    /// The classic-MPC baseline: one subproblem without a terminal set,
    /// verified over the horizon only.
    #[inline(always)]
    fn horizon_only(&mut self, x: &[f64], u_out: &mut [f64]) -> Status {
        let mut iterations = 0;
        if !self.st.fail_solver {
            self.u.copy_from_slice(self.warm);
            for _ in 0..self.settings.scp_iters.max(1) {
                self.predict_into_ref();
                self.linearize();
                let out = solve_stages!(self, NO_SET, 0.0);
                iterations += out.iterations;
                clamp(self.u, self.lo, self.hi);
                if self.u.iter().all(|v| v.is_finite()) && self.verify(x, NO_SET) {
                    self.plan.copy_from_slice(self.u);
                    self.plan_x.copy_from_slice(self.cand_x);
                    self.st.has_plan = true;
                    self.st.plan_set = NO_SET;
                    self.st.since_solve = 0;
                    return self.apply(u_out, Status::HorizonOnly { iterations });
                }
                if !self.st.linearized {
                    break;
                }
            }
        }
        self.st.has_plan = false;
        self.best_effort(x, u_out)
    }

    /// A lower bound on the eq. 9 cost of any plan ending in `C_j`: its
    /// terminal term. For `x ∈ C_j`, `‖goal − x̄‖_P ≤ √λ_max(P)‖goal − x‖ + 1`
    /// and `λ_max(P) ≤ tr P`, so `‖goal − x‖ ≥ (‖goal − x̄‖_P − 1)/√tr P`;
    /// the terminal weight is bounded below by its Gershgorin bound. No
    /// eigenvalue solver is needed on the target.
    #[inline(always)]
    fn cost_floor(&mut self, j: usize) -> f64 {
        let nx = self.model.dims().nx;
        let set = self.model.terminal(j);
        let cost = self.model.cost();
        for i in 0..nx {
            self.v1[i] = cost.goal[i] - set.center[i];
        }
        matvec(set.p, nx, nx, self.v1, self.v2);
        let dist_p = crate::dense::sqrt(dot(self.v1, self.v2).max(0.0));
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

    /// A necessary condition for reaching `C_j` at step N: with the free
    /// response `e_N`, `w = x̄ − e_N` and `v = P w`, some admissible input
    /// sequence must push `vᵀx_N` up to `min_{x ∈ C_j} vᵀx = vᵀx̄ − √(wᵀPw)`.
    /// The largest `vᵀ F_N U` over the input box is its support function.
    /// Sets that fail it are skipped; the test ignores the safe set, so it
    /// never skips a reachable set.
    #[inline(always)]
    fn reachable(&mut self, j: usize) -> bool {
        let d = self.model.dims();
        let nx = d.nx;
        let nu_t = d.horizon * d.nu;
        let set = self.model.terminal(j);
        for i in 0..nx {
            self.v1[i] = set.center[i] - self.e_n[i];
        }
        matvec(set.p, nx, nx, self.v1, self.v2);
        let wpw = dot(self.v1, self.v2);
        if wpw <= 1.0 {
            return true;
        }
        // vᵀ(x̄ − e_N) − √(wᵀPw) = wᵀPw − √(wᵀPw) is what the inputs must supply.
        let need = wpw - crate::dense::sqrt(wpw);
        let mut supply = 0.0;
        for col in 0..nu_t {
            let mut a = 0.0;
            for i in 0..nx {
                a += self.v2[i] * self.f_n[i * nu_t + col];
            }
            supply += if a > 0.0 {
                a * self.hi[col]
            } else {
                a * self.lo[col]
            };
        }
        supply >= need * (1.0 - 1e-9)
    }

    /// Sets are tried with the last chosen set first.
    #[inline(always)]
    fn set_by_rank(&mut self, rank: usize) -> usize {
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

    /// The warm start: the shifted verified plan with the set's law
    /// appended, or else the law of a set containing the state rolled out,
    /// or else the goal input.
    #[inline(always)]
    fn warm_start(&mut self, x: &[f64]) {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        if self.st.has_plan {
            self.shifted_plan();
            return;
        }
        let inside = (0..d.n_sets).find(|&j| self.model.h(j, x) >= 0.0);
        self.ref_x[..nx].copy_from_slice(&x[..nx]);
        for k in 0..n {
            match inside {
                Some(j) => {
                    let set = self.model.terminal(j);
                    backup_input(&set, &self.ref_x[k * nx..(k + 1) * nx], self.u_tmp);
                }
                None => self.u_tmp.copy_from_slice(self.model.cost().goal_input),
            }
            clamp(self.u_tmp, self.model.u_lower(), self.model.u_upper());
            self.warm[k * nu..(k + 1) * nu].copy_from_slice(self.u_tmp);
            let (head, tail) = self.ref_x.split_at_mut((k + 1) * nx);
            self.model
                .step(&head[k * nx..], self.u_tmp, &mut tail[..nx]);
        }
    }

    /// `warm ← (u_1, …, u_{N−1}, u_N)` from the plan, with `u_N` the
    /// terminal set's law at `x_N` (the goal input for a horizon-only plan).
    #[inline(always)]
    fn shifted_plan(&mut self) {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nu_t = n * nu;
        self.warm[..nu_t - nu].copy_from_slice(&self.plan[nu..]);
        if self.st.plan_set < d.n_sets {
            let set = self.model.terminal(self.st.plan_set);
            backup_input(&set, &self.plan_x[n * nx..(n + 1) * nx], self.u_tmp);
        } else {
            self.u_tmp.copy_from_slice(self.model.cost().goal_input);
        }
        clamp(self.u_tmp, self.model.u_lower(), self.model.u_upper());
        self.warm[nu_t - nu..].copy_from_slice(self.u_tmp);
    }

    /// Solves the subproblem for set `j`, verifying each SCP round's
    /// candidate; leaves the best verified one in `cand`/`cand_x` and
    /// returns its objective, if any, with the iterations spent either way.
    #[inline(always)]
    fn solve_set(&mut self, j: usize, x: &[f64]) -> (Option<f64>, usize) {
        let mut result: Option<f64> = None;
        let mut its = 0;
        self.u.copy_from_slice(self.warm);
        // The reference for the linearization starts at the warm start's
        // predicted states.
        self.predict_into_ref();
        for round in 0..self.settings.scp_iters.max(1) {
            self.linearize();
            // The first round for the plan's own set starts from the plan's
            // slacks and duals, shifted one stage like the plan; a retry
            // starts from scratch.
            let warm = round == 0 && self.st.has_duals && self.st.has_plan && j == self.st.plan_set;
            if warm {
                self.shift_duals(j);
            }
            let out = solve_stages!(self, j, self.settings.terminal_margin, warm);
            its += out.iterations;
            clamp(self.u, self.lo, self.hi);
            if !self.u.iter().all(|v| v.is_finite()) {
                break;
            }
            let verified = self.verify(x, j);
            // A cold solve whose duals exploded found the set out of reach;
            // re-linearizing at its plan would not bring it closer.
            if !verified && out.infeasible && !warm {
                break;
            }
            if verified {
                let obj = out.objective;
                if result.is_none_or(|best| obj < best - 1e-12 * (1.0 + best.abs())) {
                    result = Some(obj);
                    self.cand.copy_from_slice(self.u);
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
                && (!self.settings.scp_refine
                    || !active
                    || change <= 1e-9 * (1.0 + crate::dense::amax(self.ref_x)))
            {
                break;
            }
        }
        // `cand_x` must hold the states of `cand`.
        if result.is_some() {
            self.u.copy_from_slice(self.cand);
            self.verify(x, j);
        }
        (result, its)
    }

    /// Stores the slacks and duals of the last solve as the plan's.
    #[inline(always)]
    fn keep_duals(&mut self) {
        let d = self.work.duals();
        if d.s.len() == self.plan_s.len()
            && d.z.len() == self.plan_z.len()
            && d.zb.len() == self.plan_zb.len()
        {
            self.plan_s.copy_from_slice(d.s);
            self.plan_z.copy_from_slice(d.z);
            self.plan_zb.copy_from_slice(d.zb);
            self.st.has_duals = true;
        } else {
            self.st.has_duals = false;
        }
    }

    /// The plan's slacks and duals shifted one stage earlier, like the plan
    /// itself, into `warm_s`, `warm_z`, `warm_zb`: every constraint takes
    /// the values of the same constraint one stage later, and the last
    /// stage, which has no successor, keeps its own.
    #[inline(always)]
    fn shift_duals(&mut self, j: usize) {
        let d = self.model.dims();
        let (n, nu) = (d.horizon, d.nu);
        let nv = n * nu;
        // Constraint `from` of the plan becomes constraint `to`; offsets
        // out of range (impossible: both have this set's layout) are skipped.
        let (ws, wz, ps, pz) = (
            &mut *self.warm_s,
            &mut *self.warm_z,
            &*self.plan_s,
            &*self.plan_z,
        );
        let mut put = |to: usize, from: usize| {
            if let (Some(s), Some(z), Some(&s0), Some(&z0)) =
                (ws.get_mut(to), wz.get_mut(to), ps.get(from), pz.get(from))
            {
                *s = s0;
                *z = z0;
            }
        };
        for k in 0..=n {
            let to = stage_offset(d, k, j);
            // Safe-set constraints (stages 1 … N) come first in a stage.
            if k >= 1 {
                let from = stage_offset(d, (k + 1).min(n), j);
                for i in 0..d.n_safe {
                    put(to + i, from + i);
                }
            }
            // Then the input rows (stages 0 … N−1), from the next stage
            // that has them.
            if k < n {
                let src = if k + 1 < n { k + 1 } else { k };
                let from = stage_offset(d, src, j) + if src >= 1 { d.n_safe } else { 0 };
                let to = to + if k >= 1 { d.n_safe } else { 0 };
                for r in 0..d.n_rows {
                    put(to + r, from + r);
                }
            }
            // The terminal constraint stays where it is.
            if k == n {
                put(to + d.n_safe, to + d.n_safe);
            }
        }
        // Bounds: lower ones, then upper ones, stage-major.
        for block in [0, nv] {
            for i in 0..nv {
                let from = if i + nu < nv { i + nu } else { i };
                self.warm_zb[block + i] = self.plan_zb[block + from];
            }
        }
    }

    /// The tangent halfspaces of the linearized safe-set constraints at the
    /// reference: `−g(r) − ∇g(r)ᵀ(x − r) + margin ≤ 0` as `aᵀx + b ≤ 0`.
    #[inline(always)]
    fn linearize(&mut self) {
        if !self.st.linearized {
            return;
        }
        let d = self.model.dims();
        let nx = d.nx;
        for k in 1..=d.horizon {
            let r = &self.ref_x[k * nx..(k + 1) * nx];
            self.model.safe_values(r, self.g);
            for i in 0..d.n_safe {
                if self.model.safe_kind(i) == SafeKind::Concave {
                    continue;
                }
                let at = (k - 1) * d.n_safe + i;
                let a = &mut self.lin_a[at * nx..(at + 1) * nx];
                self.model.safe_gradient(i, r, a);
                let mut b = -self.g[i] + self.settings.safe_margin;
                for l in 0..nx {
                    b += a[l] * r[l];
                    a[l] = -a[l];
                }
                self.lin_b[at] = b;
            }
        }
    }

    /// Whether any linearized safe-set row of the last solve is within 1e-6
    /// of its bound.
    #[inline(always)]
    fn linearized_active(&self, set: usize) -> bool {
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
    fn predict_into_ref(&mut self) -> f64 {
        let d = self.model.dims();
        let (nx, nu) = (d.nx, d.nu);
        let mut change = 0.0f64;
        self.ref_x[..nx].copy_from_slice(self.x_now);
        for k in 0..d.horizon {
            self.model.step(
                &self.ref_x[k * nx..(k + 1) * nx],
                &self.u[k * nu..(k + 1) * nu],
                self.v4,
            );
            for i in 0..nx {
                let delta = self.v4[i] - self.ref_x[(k + 1) * nx + i];
                change = change.max(if delta < 0.0 { -delta } else { delta });
                self.ref_x[(k + 1) * nx + i] = self.v4[i];
            }
        }
        change
    }

    /// Rolls `u` out from `x` on the exact model into `cand_x` and checks
    /// every condition; the margins are zero: inputs inside their bounds,
    /// `g_i ≥ 0` at x_1..x_N, `h_j(x_N) ≥ 0` (unless `j` is [`NO_SET`]),
    /// all finite.
    #[inline(always)]
    fn verify(&mut self, x: &[f64], j: usize) -> bool {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let (lo, hi) = (self.model.u_lower(), self.model.u_upper());
        let (rows, rhs) = (self.model.rows(), self.model.rows_rhs());
        self.cand_x[..nx].copy_from_slice(&x[..nx]);
        for k in 0..n {
            let uk = &self.u[k * nu..(k + 1) * nu];
            for i in 0..nu {
                if !(uk[i] >= lo[i] && uk[i] <= hi[i]) {
                    return false;
                }
            }
            for r in 0..d.n_rows {
                if !(dot(&rows[r * nu..(r + 1) * nu], uk) <= rhs[r]) {
                    return false;
                }
            }
            let (head, tail) = self.cand_x.split_at_mut((k + 1) * nx);
            self.model.step(&head[k * nx..], uk, &mut tail[..nx]);
            let xk = &tail[..nx];
            if !xk.iter().all(|v| v.is_finite()) {
                return false;
            }
            self.model.safe_values(xk, self.g);
            if !self.g.iter().all(|g| *g >= 0.0) {
                return false;
            }
        }
        j == NO_SET || self.model.h(j, &self.cand_x[n * nx..(n + 1) * nx]) >= 0.0
    }

    /// No new plan verified: Theorem 1's shifted plan, the local law, or a
    /// best-effort input, in that order.
    #[inline(always)]
    fn fallback(&mut self, x: &[f64], u_out: &mut [f64]) -> Status {
        let d = self.model.dims();
        if self.st.has_plan {
            // `warm` holds the shifted plan; verify it from the actual state.
            self.u.copy_from_slice(self.warm);
            if self.verify(x, self.st.plan_set) {
                self.plan.copy_from_slice(self.u);
                self.plan_x.copy_from_slice(self.cand_x);
                self.st.since_solve += 1;
                // The stored duals belong to the plan before the shift.
                self.st.has_duals = false;
                let status = Status::Fallback {
                    steps_since_solve: self.st.since_solve,
                    set: self.st.plan_set,
                };
                return self.apply(u_out, status);
            }
            self.st.has_plan = false;
        }
        if let Some(j) = (0..d.n_sets).find(|&j| self.model.h(j, x) >= 0.0) {
            let set = self.model.terminal(j);
            backup_input(&set, x, self.u_tmp);
            clamp(self.u_tmp, self.model.u_lower(), self.model.u_upper());
            u_out[..d.nu].copy_from_slice(self.u_tmp);
            self.remember(u_out);
            return Status::BackupLaw { set: j };
        }
        self.best_effort(x, u_out)
    }

    /// Steers towards the nearest set with the terminal constraint dropped
    /// and a heavy terminal penalty instead.
    #[inline(always)]
    fn best_effort(&mut self, x: &[f64], u_out: &mut [f64]) -> Status {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nxi = nx + nu;
        // The nearest set by h at the warm start's terminal state.
        let mut nearest = 0;
        let mut best_h = f64::NEG_INFINITY;
        for j in 0..d.n_sets {
            let hj = self.model.h(j, &self.ref_x[n * nx..(n + 1) * nx]);
            if hj > best_h {
                best_h = hj;
                nearest = j;
            }
        }
        let mut violation = f64::INFINITY;
        if !self.st.fail_solver {
            self.stage_costs(Mode::Control, None);
            // w (x_N − x̄)ᵀP(x_N − x̄) added to the last stage pulls x_N into C_j.
            let set = self.model.terminal(nearest);
            let weight = 1e4 * (1.0 + trace(self.model.cost().p, nx));
            matvec(set.p, nx, nx, set.center, self.v1);
            let q2 = nxi * nxi;
            for i in 0..nx {
                for j in 0..nx {
                    self.cost_q[2 * q2 + i * nxi + j] += 2.0 * weight * set.p[i * nx + j];
                }
                self.cost_qv[2 * nxi + i] -= 2.0 * weight * self.v1[i];
            }
            self.st.cost_constant += weight * dot(set.center, self.v1);
            self.u.copy_from_slice(self.warm);
            self.predict_into_ref();
            self.linearize();
            let _ = solve_stages!(self, NO_SET, 0.0);
            clamp(self.u, self.lo, self.hi);
            if self.u.iter().all(|v| v.is_finite()) {
                self.verify(x, NO_SET);
                let xn = &self.cand_x[n * nx..(n + 1) * nx];
                for j in 0..d.n_sets {
                    let v = (-self.model.h(j, xn)).max(0.0);
                    if v < violation {
                        violation = v;
                    }
                }
                u_out[..nu].copy_from_slice(&self.u[..nu]);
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
    fn invalid(&mut self, u_out: &mut [f64]) -> Status {
        let nu = self.model.dims().nu;
        if u_out.len() < nu {
            return Status::InvalidState;
        }
        if self.st.has_plan {
            // The plan's next input, u_1 (u_0 with a horizon of one), does
            // not depend on the state.
            let start = if self.model.dims().horizon > 1 { nu } else { 0 };
            u_out[..nu].copy_from_slice(&self.plan[start..start + nu]);
            clamp(&mut u_out[..nu], self.model.u_lower(), self.model.u_upper());
        } else {
            self.hold(u_out);
        }
        Status::InvalidState
    }

    #[inline(always)]
    fn hold(&mut self, u_out: &mut [f64]) {
        let nu = self.model.dims().nu;
        if self.st.has_prev_input {
            u_out[..nu].copy_from_slice(self.u_prev);
        } else {
            u_out[..nu].copy_from_slice(self.model.cost().goal_input);
        }
        clamp(&mut u_out[..nu], self.model.u_lower(), self.model.u_upper());
    }

    #[inline(always)]
    fn apply(&mut self, u_out: &mut [f64], status: Status) -> Status {
        let nu = self.model.dims().nu;
        u_out[..nu].copy_from_slice(&self.plan[..nu]);
        self.remember(u_out);
        status
    }

    #[inline(always)]
    fn remember(&mut self, u: &[f64]) {
        self.u_prev.copy_from_slice(&u[..self.model.dims().nu]);
        self.st.has_prev_input = true;
    }
}

/// The data of the last subproblem set up by
/// [`Controller::solve_subproblem`], for rebuilding it elsewhere (the
/// Clarabel reference): minimize the eq. 9 cost from `state` over the
/// inputs within their bounds, subject to the safe-set constraints at
/// x_1..x_N (concave ones exactly, the others by their tangent halfspaces
/// at `reference`), the input rows and the terminal set, each tightened by
/// its margin. Without a previous input the rate term of `u_0` is absent.
#[derive(Debug, Clone, Copy)]
pub struct Subproblem<'a> {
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

/// A verified plan, for plotting and inspection.
#[derive(Debug, Clone, Copy)]
pub struct Plan<'a> {
    /// `x_0, …, x_N`, each `nx` long, concatenated.
    pub states: &'a [f64],
    /// `u_0, …, u_{N−1}`, each `nu` long, concatenated.
    pub inputs: &'a [f64],
    /// The terminal set `x_N` lies in (`usize::MAX` for a horizon-only plan).
    pub set: usize,
}

/// Clamps every entry of `u` into its bounds, `lo`/`hi` repeating when they
/// are shorter (one stage's bounds for a whole plan); NaN becomes the
/// middle of the box. `max`/`min` rather than `f64::clamp`, which panics on
/// bounds it cannot order.
#[inline(always)]
fn clamp(u: &mut [f64], lo: &[f64], hi: &[f64]) {
    let (nl, nh) = (lo.len().max(1), hi.len().max(1));
    for (i, u) in u.iter_mut().enumerate() {
        let (Some(&l), Some(&h)) = (lo.get(i % nl), hi.get(i % nh)) else {
            continue;
        };
        *u = if u.is_nan() {
            0.5 * (l + h)
        } else {
            u.max(l).min(h)
        };
    }
}

/// The trace of an n × n matrix.
#[inline(always)]
fn trace(m: &[f64], n: usize) -> f64 {
    m.iter().step_by(n + 1).take(n).sum()
}

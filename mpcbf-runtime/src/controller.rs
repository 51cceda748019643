//! The MPCBF controller (paper eq. 9) and safety filter (eq. 10).
//!
//! Every step:
//! 1. condense the prediction `x_k = F_k U + e_k` (F is fixed; e depends on
//!    the state);
//! 2. for each terminal set `C_j`, in order of closeness, solve the convex
//!    subproblem by interior point, with obstacles replaced by tangent
//!    halfspaces at a reference trajectory (sequential convex programming,
//!    at most `scp_iters` rounds), warm-started from the shifted plan;
//! 3. roll every candidate out on the exact model and **verify** it: inputs
//!    in bounds, every safe-set constraint at every predicted state,
//!    `h_j(x_N) ≥ 0`, everything finite;
//! 4. apply the best verified plan, or else the previous verified plan
//!    shifted with `K_j` appended (the construction in the proof of
//!    Theorem 1), or else the local law of a set containing the state, or
//!    else a best-effort input, and say which in the [`Status`].

use crate::dense::{dot, matvec};
use crate::ipm::{self, Constraints, Work, take};
use crate::model::{Dims, Model, SafeKind, backup_input};

/// Builds the condensed constraints of one subproblem from the controller's
/// fields and solves it with `h_work`, `f_vec` and the bounds. A macro, not
/// a method, because the solver borrows disjoint fields of the controller.
macro_rules! solve_condensed {
    ($c:ident, $set:expr, $terminal_margin:expr) => {{
        let mut cons = Condensed {
            model: &$c.model,
            d: $c.d,
            f_mat: $c.f_mat,
            e: $c.e,
            ref_x: $c.ref_x,
            set: $set,
            safe_margin: $c.settings.safe_margin,
            terminal_margin: $terminal_margin,
            x: $c.v3,
            grad: $c.v4,
            g: $c.g,
            g_ref: $c.g_ref,
            hess: $c.hess,
            t1: $c.v1,
            t2: $c.v2,
            lin_const: $c.lin_const,
            h_term: $c.h_term,
            ready: false,
        };
        ipm::solve(
            $c.h_work,
            $c.f_vec,
            $c.lo,
            $c.hi,
            &mut cons,
            &mut $c.work,
            $c.u,
            &$c.settings.solver,
        )
    }};
}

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
    /// The state contained NaN or infinity; a bounded fallback input was
    /// applied and the plan was left as it was.
    InvalidState,
}

/// Controller settings; defaults in [`Settings::default`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// The interior-point settings.
    pub solver: ipm::Settings,
    /// Sequential-convex rounds per terminal set. Default 2.
    pub scp_iters: usize,
    /// Safe-set constraints are tightened by this much in the subproblems
    /// so that solutions verify with room to spare. Default 1e-7.
    pub safe_margin: f64,
    /// Terminal constraints `h_j ≥ margin` in the subproblems. Default 1e-6.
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
            safe_margin: 1e-7,
            terminal_margin: 1e-6,
            filter_regularization: 1e-4,
        }
    }
}

/// Floats of workspace a controller for these dimensions needs.
pub const fn workspace_len(d: Dims) -> usize {
    let nu_t = d.horizon * d.nu;
    let p = n_constraints(d);
    let nx1 = (d.horizon + 1) * d.nx;
    d.horizon * d.nx * nu_t // F
        + (3 + d.n_sets) * nu_t * nu_t // H (controller, filter, work), terminal Hessians
        + 8 * nu_t // f, u, warm, best, plan, cand, lo, hi
        + 5 * nx1 // e, plan_x, cand_x, best_x, ref_x
        + 2 * d.n_safe + d.nx * d.nx + 4 * d.nx + d.nu * 2 + p // scratch
        + ipm::work_len(nu_t, p)
}

/// General constraints of one subproblem: safe set at x_1..x_N, polytopic
/// rows at u_0..u_{N−1}, and the terminal constraint.
pub const fn n_constraints(d: Dims) -> usize {
    d.horizon * d.n_safe + d.horizon * d.n_rows + 1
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
    // Condensed prediction and costs.
    f_mat: &'w mut [f64],
    h_ctrl: &'w mut [f64],
    h_filt: &'w mut [f64],
    h_work: &'w mut [f64],
    /// `2 F_Nᵀ P_j F_N` for every set: constant, so computed once.
    h_term: &'w mut [f64],
    f_vec: &'w mut [f64],
    e: &'w mut [f64],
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
    // Scratch.
    g: &'w mut [f64],
    g_ref: &'w mut [f64],
    hess: &'w mut [f64],
    v1: &'w mut [f64],
    v2: &'w mut [f64],
    v3: &'w mut [f64],
    v4: &'w mut [f64],
    u_prev: &'w mut [f64],
    u_tmp: &'w mut [f64],
    lin_const: &'w mut [f64],
    work: Work<'w>,
    // State of the plan.
    has_plan: bool,
    plan_set: usize,
    since_solve: usize,
    has_prev_input: bool,
    fail_solver: bool,
    /// Whether any safe-set constraint is linearized (then SCP rounds help).
    linearized: bool,
    last_iterations: usize,
    /// The eq. 9 cost minus the subproblem objective (constant in U).
    cost_constant: f64,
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

impl<'w, M: Model> Controller<'w, M> {
    /// Builds a controller; `buf` must hold [`workspace_len`]`(model.dims())`
    /// floats. This precomputes the condensed prediction and Hessians.
    pub fn new(model: M, buf: &'w mut [f64], settings: Settings) -> Result<Self, BuildError> {
        let d = model.dims();
        if d.nx == 0 || d.nu == 0 || d.horizon == 0 || d.n_sets == 0 {
            return Err(BuildError::BadDimensions);
        }
        let needed = workspace_len(d);
        if buf.len() < needed {
            return Err(BuildError::WorkspaceTooSmall { needed });
        }
        let nu_t = d.horizon * d.nu;
        let nx1 = (d.horizon + 1) * d.nx;
        let mut b = buf;
        let f_mat = take(&mut b, d.horizon * d.nx * nu_t);
        let h_ctrl = take(&mut b, nu_t * nu_t);
        let h_filt = take(&mut b, nu_t * nu_t);
        let h_work = take(&mut b, nu_t * nu_t);
        let h_term = take(&mut b, d.n_sets * nu_t * nu_t);
        let f_vec = take(&mut b, nu_t);
        let u = take(&mut b, nu_t);
        let warm = take(&mut b, nu_t);
        let best = take(&mut b, nu_t);
        let plan = take(&mut b, nu_t);
        let cand = take(&mut b, nu_t);
        let lo = take(&mut b, nu_t);
        let hi = take(&mut b, nu_t);
        let e = take(&mut b, nx1);
        let plan_x = take(&mut b, nx1);
        let cand_x = take(&mut b, nx1);
        let best_x = take(&mut b, nx1);
        let ref_x = take(&mut b, nx1);
        let g = take(&mut b, d.n_safe);
        let g_ref = take(&mut b, d.n_safe);
        let hess = take(&mut b, d.nx * d.nx);
        let v1 = take(&mut b, d.nx);
        let v2 = take(&mut b, d.nx);
        let v3 = take(&mut b, d.nx);
        let v4 = take(&mut b, d.nx);
        let u_prev = take(&mut b, d.nu);
        let u_tmp = take(&mut b, d.nu);
        let lin_const = take(&mut b, n_constraints(d));
        let work = match Work::new(b, nu_t, n_constraints(d)) {
            Some(w) => w,
            None => return Err(BuildError::WorkspaceTooSmall { needed }),
        };
        let mut c = Controller {
            model,
            d,
            settings,
            f_mat,
            h_ctrl,
            h_filt,
            h_work,
            h_term,
            f_vec,
            e,
            u,
            warm,
            best,
            plan,
            cand,
            lo,
            hi,
            plan_x,
            cand_x,
            best_x,
            ref_x,
            g,
            g_ref,
            hess,
            v1,
            v2,
            v3,
            v4,
            u_prev,
            u_tmp,
            lin_const,
            work,
            has_plan: false,
            plan_set: 0,
            since_solve: 0,
            has_prev_input: false,
            fail_solver: false,
            linearized: false,
            last_iterations: 0,
            cost_constant: 0.0,
        };
        c.linearized = (0..d.n_safe).any(|i| c.model.safe_kind(i) != SafeKind::Concave);
        c.precompute();
        Ok(c)
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// Forgets the plan and the previous input.
    pub fn reset(&mut self) {
        self.has_plan = false;
        self.has_prev_input = false;
        self.since_solve = 0;
    }

    /// The current verified plan: predicted states `x_0..x_N` (row per
    /// state, flattened), inputs `u_0..u_{N−1}`, and the terminal set.
    pub fn plan(&self) -> Option<Plan<'_>> {
        self.has_plan.then_some(Plan {
            states: self.plan_x,
            inputs: self.plan,
            set: self.plan_set,
        })
    }

    /// Makes every subproblem solve fail, to exercise the fallback path in
    /// tests and fault-injection runs.
    pub fn inject_solver_failure(&mut self, on: bool) {
        self.fail_solver = on;
    }

    /// One control step of the MPCBF controller (eq. 9): writes the input to
    /// apply into `u_out` and says where it came from.
    pub fn step(&mut self, x: &[f64], u_out: &mut [f64]) -> Status {
        self.run(x, None, u_out)
    }

    /// One step of the MPCBF safety filter (eq. 10): the input closest to
    /// `u_ref` whose plan is verified safe.
    pub fn filter(&mut self, x: &[f64], u_ref: &[f64], u_out: &mut [f64]) -> Status {
        self.run(x, Some(u_ref), u_out)
    }

    /// For tests and benchmarks: sets up the convex subproblem of terminal
    /// set `j` from state `x` exactly as the first SCP round of
    /// [`Controller::step`] does (same warm start, same linearization), solves
    /// it once without verification, and returns the objective
    /// `½UᵀHU + fᵀU` if the solver converged. [`Controller::subproblem`]
    /// then exposes its data.
    pub fn solve_subproblem(&mut self, x: &[f64], j: usize) -> Option<f64> {
        if j >= self.d.n_sets || x.len() < self.d.nx || x.iter().any(|v| !v.is_finite()) {
            return None;
        }
        self.free_response(x);
        self.warm_start(x);
        self.linear_cost(Mode::Control, None);
        self.u.copy_from_slice(self.warm);
        self.predict_into_ref();
        self.h_work.copy_from_slice(self.h_ctrl);
        let out = solve_condensed!(self, j, self.settings.terminal_margin);
        self.last_iterations = out.iterations;
        out.converged.then_some(out.objective)
    }

    /// Interior-point iterations of the last [`Controller::solve_subproblem`].
    pub fn last_iterations(&self) -> usize {
        self.last_iterations
    }

    /// The data of the last subproblem set up (see
    /// [`Controller::solve_subproblem`]).
    pub fn subproblem(&self) -> Subproblem<'_> {
        Subproblem {
            prediction: self.f_mat,
            free_response: self.e,
            hessian: self.h_ctrl,
            linear: self.f_vec,
            lower: self.lo,
            upper: self.hi,
            reference: self.ref_x,
            solution: self.u,
            safe_margin: self.settings.safe_margin,
            terminal_margin: self.settings.terminal_margin,
        }
    }

    fn precompute(&mut self) {
        let d = self.d;
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nu_t = n * nu;
        let (a, b) = (self.model.a(), self.model.b());
        // F_{k+1} = A F_k + B E_k, row block k holds F_{k+1}.
        self.f_mat.fill(0.0);
        for k in 0..n {
            for i in 0..nx {
                for col in 0..nu_t {
                    let mut v = 0.0;
                    if k > 0 {
                        for l in 0..nx {
                            v += a[i * nx + l] * self.f_mat[((k - 1) * nx + l) * nu_t + col];
                        }
                    }
                    if col / nu == k {
                        v += b[i * nu + col % nu];
                    }
                    self.f_mat[(k * nx + i) * nu_t + col] = v;
                }
            }
        }
        let cost = self.model.cost();
        // H = 2 (Σ F_kᵀ Q F_k + F_Nᵀ P F_N + blockdiag R + rate terms).
        self.h_ctrl.fill(0.0);
        for k in 1..=n {
            let w = if k == n { cost.p } else { cost.q };
            add_ftwf(
                self.h_ctrl,
                &self.f_mat[(k - 1) * nx * nu_t..k * nx * nu_t],
                w,
                nx,
                nu_t,
                k * nu,
                2.0,
            );
        }
        for k in 0..n {
            for i in 0..nu {
                for j in 0..nu {
                    let (r, s) = (cost.r[i * nu + j], cost.s[i * nu + j]);
                    let (ri, cj) = (k * nu + i, k * nu + j);
                    self.h_ctrl[ri * nu_t + cj] += 2.0 * (r + s);
                    if k + 1 < n {
                        self.h_ctrl[ri * nu_t + cj] += 2.0 * s;
                        let (rn, cn) = ((k + 1) * nu + i, (k + 1) * nu + j);
                        self.h_ctrl[rn * nu_t + cj] -= 2.0 * s;
                        self.h_ctrl[ri * nu_t + cn] -= 2.0 * s;
                    }
                }
            }
        }
        // A tiny ridge keeps H positive definite when R = S = 0.
        for i in 0..nu_t {
            self.h_ctrl[i * nu_t + i] += 1e-9;
        }
        // Filter: ‖u_0 − u_ref‖² + ε ‖U − U_warm‖².
        self.h_filt.fill(0.0);
        for i in 0..nu_t {
            self.h_filt[i * nu_t + i] =
                2.0 * self.settings.filter_regularization + if i < nu { 2.0 } else { 0.0 };
        }
        self.h_term.fill(0.0);
        for j in 0..d.n_sets {
            let set = self.model.terminal(j);
            let fn_rows = &self.f_mat[(n - 1) * nx * nu_t..n * nx * nu_t];
            add_ftwf(
                &mut self.h_term[j * nu_t * nu_t..(j + 1) * nu_t * nu_t],
                fn_rows,
                set.p,
                nx,
                nu_t,
                nu_t,
                2.0,
            );
        }
        let (lo, hi) = (self.model.u_lower(), self.model.u_upper());
        for k in 0..n {
            for i in 0..nu {
                self.lo[k * nu + i] = lo[i];
                self.hi[k * nu + i] = hi[i];
            }
        }
    }

    /// Free response `e_k` (U = 0) from `x`.
    fn free_response(&mut self, x: &[f64]) {
        let nx = self.d.nx;
        self.e[..nx].copy_from_slice(x);
        let zero = &mut *self.u_tmp;
        zero.fill(0.0);
        for k in 0..self.d.horizon {
            let (head, tail) = self.e.split_at_mut((k + 1) * nx);
            self.model.step(&head[k * nx..], zero, &mut tail[..nx]);
        }
    }

    /// Linear cost term for the mode.
    fn linear_cost(&mut self, mode: Mode, u_ref: Option<&[f64]>) {
        let d = self.d;
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nu_t = n * nu;
        let cost = self.model.cost();
        self.f_vec.fill(0.0);
        self.cost_constant = 0.0;
        match mode {
            Mode::Control => {
                for k in 1..=n {
                    let w = if k == n { cost.p } else { cost.q };
                    for i in 0..nx {
                        self.v1[i] = self.e[k * nx + i] - cost.goal[i];
                    }
                    matvec(w, nx, nx, self.v1, self.v2);
                    // The part of the cost that U does not change, so that
                    // objective + constant is the true eq. 9 cost.
                    self.cost_constant += dot(self.v1, self.v2);
                    let fk = &self.f_mat[(k - 1) * nx * nu_t..k * nx * nu_t];
                    for i in 0..nx {
                        let c = 2.0 * self.v2[i];
                        for col in 0..nu_t {
                            self.f_vec[col] += c * fk[i * nu_t + col];
                        }
                    }
                }
                for i in 0..nu {
                    for j in 0..nu {
                        self.cost_constant +=
                            n as f64 * cost.goal_input[i] * cost.r[i * nu + j] * cost.goal_input[j];
                        if self.has_prev_input {
                            self.cost_constant +=
                                self.u_prev[i] * cost.s[i * nu + j] * self.u_prev[j];
                        }
                    }
                }
                for k in 0..n {
                    for i in 0..nu {
                        let mut v = 0.0;
                        for j in 0..nu {
                            v -= 2.0 * cost.r[i * nu + j] * cost.goal_input[j];
                            if k == 0 && self.has_prev_input {
                                v -= 2.0 * cost.s[i * nu + j] * self.u_prev[j];
                            }
                        }
                        self.f_vec[k * nu + i] += v;
                    }
                }
            }
            Mode::Filter => {
                let eps = self.settings.filter_regularization;
                for i in 0..nu_t {
                    self.f_vec[i] = -2.0 * eps * self.warm[i];
                }
                if let Some(r) = u_ref {
                    for i in 0..nu {
                        self.f_vec[i] -= 2.0 * r[i];
                    }
                }
            }
        }
    }

    fn run(&mut self, x: &[f64], u_ref: Option<&[f64]>, u_out: &mut [f64]) -> Status {
        let d = self.d;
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
        self.free_response(x);
        self.warm_start(x);
        self.linear_cost(mode, u_ref);

        let mut found: Option<(usize, f64)> = None;
        let mut iterations = 0;
        if !self.fail_solver {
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
                    && self.cost_floor(j) >= best + self.cost_constant
                {
                    continue;
                }
                if let Some((obj, its)) = self.solve_set(j, mode, x) {
                    iterations += its;
                    if found.is_none_or(|(_, best)| obj < best) {
                        found = Some((j, obj));
                        self.best.copy_from_slice(self.cand);
                        self.best_x.copy_from_slice(self.cand_x);
                    }
                }
            }
        }
        if let Some((j, _)) = found {
            self.plan.copy_from_slice(self.best);
            self.plan_x.copy_from_slice(self.best_x);
            self.has_plan = true;
            self.plan_set = j;
            self.since_solve = 0;
            return self.apply(u_out, Status::Optimal { set: j, iterations });
        }
        self.fallback(x, u_out)
    }

    /// A lower bound on the eq. 9 cost of any plan ending in `C_j`: its
    /// terminal term. For `x ∈ C_j`, `‖goal − x̄‖_P ≤ √λ_max(P)‖goal − x‖ + 1`
    /// and `λ_max(P) ≤ tr P`, so `‖goal − x‖ ≥ (‖goal − x̄‖_P − 1)/√tr P`;
    /// the terminal weight is bounded below by its Gershgorin bound. No
    /// eigenvalue solver is needed on the target.
    fn cost_floor(&mut self, j: usize) -> f64 {
        let nx = self.d.nx;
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
    fn reachable(&mut self, j: usize) -> bool {
        let d = self.d;
        let (nx, n) = (d.nx, d.horizon);
        let nu_t = n * d.nu;
        let set = self.model.terminal(j);
        for i in 0..nx {
            self.v1[i] = set.center[i] - self.e[n * nx + i];
        }
        matvec(set.p, nx, nx, self.v1, self.v2);
        let wpw = dot(self.v1, self.v2);
        if wpw <= 1.0 {
            return true;
        }
        // vᵀ(x̄ − e_N) − √(wᵀPw) = wᵀPw − √(wᵀPw) is what the inputs must supply.
        let need = wpw - crate::dense::sqrt(wpw);
        let fn_rows = &self.f_mat[(n - 1) * nx * nu_t..n * nx * nu_t];
        let mut supply = 0.0;
        for col in 0..nu_t {
            let mut a = 0.0;
            for i in 0..nx {
                a += self.v2[i] * fn_rows[i * nu_t + col];
            }
            supply += if a > 0.0 {
                a * self.hi[col]
            } else {
                a * self.lo[col]
            };
        }
        supply >= need * (1.0 - 1e-9)
    }

    /// Sets are tried nearest first, measured by `h_j` at the warm start's
    /// terminal state, with the last chosen set first of all.
    fn set_by_rank(&mut self, rank: usize) -> usize {
        let d = self.d;
        if self.has_plan {
            if rank == 0 {
                return self.plan_set;
            }
            let mut r = rank - 1;
            for j in 0..d.n_sets {
                if j == self.plan_set {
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
    fn warm_start(&mut self, x: &[f64]) {
        let d = self.d;
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        if self.has_plan {
            self.shifted_plan();
            return;
        }
        let inside = (0..d.n_sets).find(|&j| self.model.h(j, x) >= 0.0);
        self.ref_x[..nx].copy_from_slice(x);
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

    /// `warm ← (u_1, …, u_{N−1}, ū_j + K_j (x_N − x̄_j))` from the plan, and
    /// `ref_x` its predicted states (from the plan's own x_1).
    fn shifted_plan(&mut self) {
        let d = self.d;
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nu_t = n * nu;
        self.warm[..nu_t - nu].copy_from_slice(&self.plan[nu..]);
        let set = self.model.terminal(self.plan_set);
        backup_input(&set, &self.plan_x[n * nx..(n + 1) * nx], self.u_tmp);
        self.warm[nu_t - nu..].copy_from_slice(self.u_tmp);
        self.ref_x[..n * nx].copy_from_slice(&self.plan_x[nx..]);
        let (head, tail) = self.ref_x.split_at_mut(n * nx);
        self.model
            .step(&head[(n - 1) * nx..], self.u_tmp, &mut tail[..nx]);
    }

    /// Solves the subproblem for set `j`, verifying each SCP round's
    /// candidate; leaves the best verified one in `cand`/`cand_x`.
    fn solve_set(&mut self, j: usize, mode: Mode, x: &[f64]) -> Option<(f64, usize)> {
        let mut result: Option<(f64, usize)> = None;
        let mut its = 0;
        self.u.copy_from_slice(self.warm);
        // The reference for the linearization starts at the warm start's
        // predicted states.
        self.predict_into_ref();
        for _ in 0..self.settings.scp_iters.max(1) {
            let h_src: &[f64] = match mode {
                Mode::Control => self.h_ctrl,
                Mode::Filter => self.h_filt,
            };
            self.h_work.copy_from_slice(h_src);
            let out = solve_condensed!(self, j, self.settings.terminal_margin);
            its += out.iterations;
            clamp(self.u, self.lo, self.hi);
            if !self.u.iter().all(|v| v.is_finite()) {
                break;
            }
            let verified = self.verify(x, j);
            if verified {
                let obj = out.objective;
                if result.is_none_or(|(best, _)| obj < best - 1e-12 * (1.0 + best.abs())) {
                    result = Some((obj, its));
                    self.cand.copy_from_slice(self.u);
                } else {
                    break;
                }
            }
            // Re-linearize at the candidate's predicted states, unless the
            // plan is verified and the reference has stopped moving (then
            // another round would solve the same problem again).
            // A round only changes the solution if a linearized constraint
            // is active: with all of them slack, the convex optimum is also
            // optimal for any re-linearization that keeps them slack.
            let active = self.linearized_active();
            let change = self.predict_into_ref();
            if verified && (!active || change <= 1e-9 * (1.0 + crate::dense::amax(self.ref_x))) {
                break;
            }
        }
        // `cand_x` must hold the states of `cand`.
        if result.is_some() {
            self.u.copy_from_slice(self.cand);
            self.verify(x, j);
        }
        result.map(|(o, _)| (o, its))
    }

    /// Whether any linearized safe-set row of the last solve is within 1e-6
    /// of its bound.
    fn linearized_active(&self) -> bool {
        if !self.linearized {
            return false;
        }
        let d = self.d;
        let c = self.work.constraint_values();
        (0..d.horizon).any(|k| {
            (0..d.n_safe).any(|i| {
                self.model.safe_kind(i) != SafeKind::Concave && c[k * d.n_safe + i] > -1e-6
            })
        })
    }

    /// `ref_x ← F u + e` (the condensed prediction of the current `u`);
    /// returns the largest change of any entry.
    fn predict_into_ref(&mut self) -> f64 {
        let d = self.d;
        let (nx, n) = (d.nx, d.horizon);
        let nu_t = n * d.nu;
        let mut change = 0.0f64;
        self.ref_x[..nx].copy_from_slice(&self.e[..nx]);
        for k in 1..=n {
            for i in 0..nx {
                let row = &self.f_mat[((k - 1) * nx + i) * nu_t..((k - 1) * nx + i + 1) * nu_t];
                let v = self.e[k * nx + i] + dot(row, self.u);
                let delta = v - self.ref_x[k * nx + i];
                change = change.max(if delta < 0.0 { -delta } else { delta });
                self.ref_x[k * nx + i] = v;
            }
        }
        change
    }

    /// Rolls `u` out from `x` on the exact model into `cand_x` and checks
    /// every condition; the margins are zero: inputs inside their bounds,
    /// `g_i ≥ 0` at x_1..x_N, `h_j(x_N) ≥ 0`, all finite.
    fn verify(&mut self, x: &[f64], j: usize) -> bool {
        let d = self.d;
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
        self.model.h(j, &self.cand_x[n * nx..(n + 1) * nx]) >= 0.0
    }

    /// No new plan verified: Theorem 1's shifted plan, the local law, or a
    /// best-effort input, in that order.
    fn fallback(&mut self, x: &[f64], u_out: &mut [f64]) -> Status {
        let d = self.d;
        if self.has_plan {
            // `warm` holds the shifted plan; verify it from the actual state.
            self.u.copy_from_slice(self.warm);
            if self.verify(x, self.plan_set) {
                self.plan.copy_from_slice(self.u);
                self.plan_x.copy_from_slice(self.cand_x);
                self.since_solve += 1;
                let status = Status::Fallback {
                    steps_since_solve: self.since_solve,
                    set: self.plan_set,
                };
                return self.apply(u_out, status);
            }
            self.has_plan = false;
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
    fn best_effort(&mut self, x: &[f64], u_out: &mut [f64]) -> Status {
        let d = self.d;
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nu_t = n * nu;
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
        if !self.fail_solver {
            self.linear_cost(Mode::Control, None);
            // H + 2W F_Nᵀ P_j F_N and the matching linear term pull x_N into C_j.
            self.h_work.copy_from_slice(self.h_ctrl);
            let set = self.model.terminal(nearest);
            let weight = 1e4 * (1.0 + trace(self.model.cost().p, nx));
            let fn_rows = &self.f_mat[(n - 1) * nx * nu_t..n * nx * nu_t];
            add_ftwf(self.h_work, fn_rows, set.p, nx, nu_t, nu_t, 2.0 * weight);
            for i in 0..nx {
                self.v1[i] = self.e[n * nx + i] - set.center[i];
            }
            matvec(set.p, nx, nx, self.v1, self.v2);
            for i in 0..nx {
                let c = 2.0 * weight * self.v2[i];
                for col in 0..nu_t {
                    self.f_vec[col] += c * fn_rows[i * nu_t + col];
                }
            }
            self.u.copy_from_slice(self.warm);
            let _ = solve_condensed!(self, usize::MAX, 0.0);
            clamp(self.u, self.lo, self.hi);
            if self.u.iter().all(|v| v.is_finite()) {
                self.verify(x, nearest);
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

    fn invalid(&mut self, u_out: &mut [f64]) -> Status {
        let nu = self.d.nu;
        if u_out.len() < nu {
            return Status::InvalidState;
        }
        if self.has_plan {
            // The plan's next input, u_1 (u_0 with a horizon of one), does
            // not depend on the state.
            let start = if self.d.horizon > 1 { nu } else { 0 };
            u_out[..nu].copy_from_slice(&self.plan[start..start + nu]);
            clamp(&mut u_out[..nu], self.model.u_lower(), self.model.u_upper());
        } else {
            self.hold(u_out);
        }
        Status::InvalidState
    }

    fn hold(&mut self, u_out: &mut [f64]) {
        let nu = self.d.nu;
        if self.has_prev_input {
            u_out[..nu].copy_from_slice(self.u_prev);
        } else {
            u_out[..nu].copy_from_slice(self.model.cost().goal_input);
        }
        clamp(&mut u_out[..nu], self.model.u_lower(), self.model.u_upper());
    }

    fn apply(&mut self, u_out: &mut [f64], status: Status) -> Status {
        let nu = self.d.nu;
        u_out[..nu].copy_from_slice(&self.plan[..nu]);
        self.remember(u_out);
        status
    }

    fn remember(&mut self, u: &[f64]) {
        self.u_prev.copy_from_slice(&u[..self.d.nu]);
        self.has_prev_input = true;
    }
}

/// The data of one condensed subproblem, in the variables
/// `U = (u_0, …, u_{N−1})`: minimize `½UᵀHU + fᵀU` subject to the bounds,
/// and with `x_k = F_k U + e_k`: the safe-set constraints (concave ones
/// exactly, the others linearized at `reference`), the input rows, and the
/// terminal set, each tightened by its margin.
#[derive(Debug, Clone, Copy)]
pub struct Subproblem<'a> {
    /// `F_1 … F_N` stacked, (N·nx) × (N·nu), row-major.
    pub prediction: &'a [f64],
    /// `e_0 … e_N`, the free response.
    pub free_response: &'a [f64],
    /// `H`, (N·nu)².
    pub hessian: &'a [f64],
    /// `f`.
    pub linear: &'a [f64],
    /// Lower bounds of `U`.
    pub lower: &'a [f64],
    /// Upper bounds of `U`.
    pub upper: &'a [f64],
    /// The linearization reference `r_0 … r_N`.
    pub reference: &'a [f64],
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
    /// The terminal set `x_N` lies in.
    pub set: usize,
}

fn clamp(u: &mut [f64], lo: &[f64], hi: &[f64]) {
    for i in 0..u.len() {
        let (l, h) = (lo[i % lo.len()], hi[i % hi.len()]);
        u[i] = if u[i].is_nan() {
            0.5 * (l + h)
        } else {
            u[i].clamp(l, h)
        };
    }
}

fn trace(m: &[f64], n: usize) -> f64 {
    (0..n).map(|i| m[i * n + i]).sum()
}

/// `H += c · Fᵀ W F` for F (nx × nu_t) and W (nx × nx). Only the first
/// `cols` columns of F may be non-zero: `F_k` does not depend on inputs
/// after `u_{k−1}`, which halves the work on average.
#[allow(clippy::too_many_arguments)]
fn add_ftwf(hm: &mut [f64], f: &[f64], w: &[f64], nx: usize, nu_t: usize, cols: usize, c: f64) {
    for a in 0..nx {
        for b in 0..nx {
            let wab = c * w[a * nx + b];
            if wab == 0.0 {
                continue;
            }
            let fa = &f[a * nu_t..a * nu_t + cols];
            let fb = &f[b * nu_t..b * nu_t + cols];
            for i in 0..cols {
                let t = wab * fa[i];
                if t != 0.0 {
                    let row = &mut hm[i * nu_t..i * nu_t + cols];
                    for j in 0..cols {
                        row[j] += t * fb[j];
                    }
                }
            }
        }
    }
}

/// The general constraints of one condensed subproblem.
struct Condensed<'a, M: Model> {
    model: &'a M,
    d: Dims,
    f_mat: &'a [f64],
    e: &'a [f64],
    ref_x: &'a [f64],
    /// The terminal set, or `usize::MAX` for none (best effort).
    set: usize,
    safe_margin: f64,
    terminal_margin: f64,
    x: &'a mut [f64],
    grad: &'a mut [f64],
    g: &'a mut [f64],
    g_ref: &'a mut [f64],
    hess: &'a mut [f64],
    t1: &'a mut [f64],
    t2: &'a mut [f64],
    /// Constant parts of the affine rows, filled on the first evaluation.
    lin_const: &'a mut [f64],
    /// The precomputed terminal Hessians.
    h_term: &'a [f64],
    ready: bool,
}

impl<M: Model> Condensed<'_, M> {
    fn state(&mut self, k: usize, u: &[f64]) {
        let (nx, nu_t) = (self.d.nx, self.d.horizon * self.d.nu);
        let cols = k * self.d.nu;
        for i in 0..nx {
            let start = ((k - 1) * nx + i) * nu_t;
            self.x[i] = self.e[k * nx + i] + dot(&self.f_mat[start..start + cols], &u[..cols]);
        }
    }
}

impl<M: Model> Constraints for Condensed<'_, M> {
    fn count(&self) -> usize {
        n_constraints(self.d)
    }

    fn row_len(&self, i: usize, n: usize) -> usize {
        let d = self.d;
        let safe_rows = d.horizon * d.n_safe;
        if i < safe_rows {
            // Safe-set rows of x_k depend on u_0 … u_{k−1}.
            (i / d.n_safe.max(1) + 1) * d.nu
        } else if i < safe_rows + d.horizon * d.n_rows {
            // Input rows of u_k.
            ((i - safe_rows) / d.n_rows.max(1) + 1) * d.nu
        } else {
            n
        }
    }

    fn eval(&mut self, u: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let d = self.d;
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nu_t = n * nu;
        // Linearized safe-set rows and input rows are affine in U for the
        // whole solve: their Jacobian rows are computed on the first call
        // and kept (the solver never writes `jac`), and afterwards only
        // c = Jᵀu + const is updated.
        let first = !self.ready;
        self.ready = true;
        let mut row = 0;
        for k in 1..=n {
            let mut have_state = false;
            if first {
                let r = &self.ref_x[k * nx..(k + 1) * nx];
                self.model.safe_values(r, self.g_ref);
            }
            for i in 0..d.n_safe {
                let out = &mut jac[row * nu_t..(row + 1) * nu_t];
                if self.model.safe_kind(i) == SafeKind::Concave {
                    if !have_state {
                        self.state(k, u);
                        self.model.safe_values(self.x, self.g);
                        have_state = true;
                    }
                    self.model.safe_gradient(i, self.x, self.grad);
                    c[row] = -self.g[i] + self.safe_margin;
                    ft_into(self.f_mat, k, nx, nu_t, self.grad, -1.0, out);
                } else {
                    if first {
                        // −(g(r) + ∇g(r)ᵀ(F_k U + e_k − r)) + margin
                        //   = (−F_kᵀ∇g)ᵀU + [−g(r) − ∇gᵀ(e_k − r) + margin].
                        let r = &self.ref_x[k * nx..(k + 1) * nx];
                        self.model.safe_gradient(i, r, self.grad);
                        let mut cst = -self.g_ref[i] + self.safe_margin;
                        for l in 0..nx {
                            cst -= self.grad[l] * (self.e[k * nx + l] - r[l]);
                        }
                        self.lin_const[row] = cst;
                        ft_into(self.f_mat, k, nx, nu_t, self.grad, -1.0, out);
                    }
                    let len = k * nu;
                    c[row] = dot(&out[..len], &u[..len]) + self.lin_const[row];
                }
                row += 1;
            }
        }
        let rows = self.model.rows();
        let rhs = self.model.rows_rhs();
        for k in 0..n {
            for r in 0..d.n_rows {
                let mut v = -rhs[r];
                for i in 0..nu {
                    v += rows[r * nu + i] * u[k * nu + i];
                }
                if first {
                    let out = &mut jac[row * nu_t..(row + 1) * nu_t];
                    out.fill(0.0);
                    for i in 0..nu {
                        out[k * nu + i] = rows[r * nu + i];
                    }
                }
                c[row] = v;
                row += 1;
            }
        }
        // Terminal: (x_N − x̄)ᵀP(x_N − x̄) − 1 + margin ≤ 0.
        let out = &mut jac[row * nu_t..(row + 1) * nu_t];
        if self.set == usize::MAX {
            c[row] = -1.0;
            out.fill(0.0);
            return;
        }
        self.state(n, u);
        let set = self.model.terminal(self.set);
        for i in 0..nx {
            self.t1[i] = self.x[i] - set.center[i];
        }
        matvec(set.p, nx, nx, self.t1, self.t2);
        c[row] = dot(self.t1, self.t2) - 1.0 + self.terminal_margin;
        ft_into(self.f_mat, n, nx, nu_t, self.t2, 2.0, out);
    }

    fn add_hessian(&mut self, u: &[f64], w: &[f64], m: &mut [f64]) {
        let d = self.d;
        let (nx, n) = (d.nx, d.horizon);
        let nu_t = n * d.nu;
        for i in 0..d.n_safe {
            if self.model.safe_kind(i) != SafeKind::Concave {
                continue;
            }
            let constant = self.model.safe_hessian_constant(i);
            if constant {
                self.model.safe_hessian(i, self.x, self.hess);
            }
            for k in 1..=n {
                let wk = w[(k - 1) * d.n_safe + i];
                if wk == 0.0 {
                    continue;
                }
                if !constant {
                    self.state(k, u);
                    self.model.safe_hessian(i, self.x, self.hess);
                }
                // ∇²(−g) = −∇²g, mapped through F_k.
                let fk = &self.f_mat[(k - 1) * nx * nu_t..k * nx * nu_t];
                add_ftwf(m, fk, self.hess, nx, nu_t, k * d.nu, -wk);
            }
        }
        let mut row = n * d.n_safe;
        row += n * d.n_rows;
        if self.set != usize::MAX && w[row] != 0.0 {
            let t = &self.h_term[self.set * nu_t * nu_t..(self.set + 1) * nu_t * nu_t];
            for (mi, ti) in m[..nu_t * nu_t].iter_mut().zip(t) {
                *mi += w[row] * ti;
            }
        }
    }
}

/// `out = c · F_kᵀ v`; only the first `k·nu` entries can be non-zero.
fn ft_into(f_mat: &[f64], k: usize, nx: usize, nu_t: usize, v: &[f64], c: f64, out: &mut [f64]) {
    out.fill(0.0);
    let horizon = (f_mat.len() / (nx * nu_t)).max(1);
    let cols = k * (nu_t / horizon);
    for i in 0..nx {
        let vi = c * v[i];
        if vi != 0.0 {
            let start = ((k - 1) * nx + i) * nu_t;
            let row = &f_mat[start..start + cols];
            for j in 0..cols {
                out[j] += vi * row[j];
            }
        }
    }
}

//! A primal-dual interior-point method for stage-structured convex problems
//!
//! ```text
//! minimize    Σ_{k<N} ℓ_k(x_k, u_k) + ℓ_N(x_N)
//! subject to  x_{k+1} = A x_k + B u_k + c,   x_0 given,
//!             lo ≤ u_k ≤ hi,
//!             c_{k,i}(x_k, u_k) ≤ 0          (smooth, convex),
//! ```
//!
//! with quadratic stage costs `ℓ_k` ([`StageCost`]) and the constraints
//! supplied stage by stage by a [`Stages`] implementation.
//!
//! The iterate is the input sequence; the states are its exact rollout, so
//! the dynamics hold at every iterate and the Newton step is the step of
//! the condensed problem. That step is an unconstrained linear-quadratic
//! problem along the horizon, solved by a backward Riccati recursion and a
//! forward rollout: the work per iteration is `O(N (nx + nu)³)` plus the
//! constraint evaluations, linear in the horizon, where a condensed dense
//! factorization costs `O((N nu)³)` and builds `O(N²)`-sized Hessians.
//!
//! Mehrotra predictor-corrector, infeasible start for the slacks, at most
//! `max_iter` iterations, so the worst-case work is bounded.
//! Convergence is only a hint: the controller verifies every plan on the
//! exact model, so nothing here needs to be trusted.
//!
//! Its rooms:
//! - this module: the problem's types, the settings and the iteration loop
//!   ([`solve`]);
//! - `step`: where a solve starts, the predictor-corrector direction and
//!   the step-length rules;
//! - `layout`: the work areas of one solve, declared once;
//! - `residuals`: rollouts, constraint evaluations, the objective and the
//!   gradients of the Lagrangian;
//! - `riccati`: the Newton system stage by stage: the backward recursion
//!   that factors it, and the one adjoint recursion that both the dual
//!   residual and the Newton direction run;
//! - `active_set`: the warm step, the subproblem solved on the last step's
//!   active set over cached factors, kept only if it passes this solver's
//!   convergence test ([`warm_step`]).

mod active_set;
#[cfg(feature = "lab")]
pub use active_set::warm_step_spoiled;
pub use active_set::{MAX_ACTIVE, Refusal, WARM_ROUNDS, Warm, warm_len, warm_step};
mod farkas;
mod kernels;
pub use kernels::{Generic, Kernels};
mod iterate;
mod pattern;
mod work_areas;
pub(crate) use pattern::{MASK_BITS, SPARSE_FROM};
mod products;
mod residuals;
mod riccati;
mod step;

use crate::dense::{amax, dot};
pub use crate::layout::cut;
use iterate::{converged, evaluate, stop_reason};
pub use residuals::rollout;
use residuals::{cost_scale, objective, rollout_with, stage_gradients};
use riccati::factor;
use step::{
    interior_inputs, predictor_corrector, primal_residuals, reciprocals, start_slacks_and_duals,
    take_step,
};
pub use work_areas::work_len;
use work_areas::{SolveSizes, View};

/// The linear dynamics `x_{k+1} = A_k x_k + B_k u_k + c_k` (row-major):
/// one `(A, B, c)` for every stage when `varying` is false, else one per
/// stage, stored one after another (a nonlinear model linearized along a
/// reference).
#[derive(Debug, Clone, Copy)]
pub struct Dynamics<'a> {
    /// `A`, nx × nx (per stage when varying).
    pub a: &'a [f64],
    /// `B`, nx × nu (per stage when varying).
    pub b: &'a [f64],
    /// `c`, nx (per stage when varying).
    pub c: &'a [f64],
    /// Whether each stage has its own matrices.
    pub varying: bool,
}

/// `ℓ(x, u) = ½xᵀQx + xᵀMu + ½uᵀRu + qᵀx + rᵀu + constant` (row-major);
/// at the last stage only `Q`, `q` and `constant` count.
#[derive(Debug, Clone, Copy)]
pub struct StageCost<'a> {
    /// `Q`, nx × nx, positive semidefinite.
    pub q: &'a [f64],
    /// `M`, nx × nu.
    pub m: &'a [f64],
    /// `R`, nu × nu; `R + (bound barrier terms)` must be positive definite.
    pub r: &'a [f64],
    /// `q`, nx.
    pub qv: &'a [f64],
    /// `r`, nu.
    pub rv: &'a [f64],
    /// The constant.
    pub constant: f64,
}

/// The costs and general constraints of a problem, stage by stage. Stage
/// `k` runs from 0 to the horizon N; constraints at stage 0 see the given
/// `x_0` (so only their input part matters), and at stage N there is no
/// input. Jacobian rows are `nx + nu` wide: `∂c/∂x`, then `∂c/∂u`.
pub trait Stages {
    /// The products with the dynamics, written out for one model
    /// ([`Kernels`]), or [`Generic`]. Used only when the solve's dynamics
    /// are time-invariant and are the ones the kernels hold.
    type Kernels: Kernels;
    /// The problem's shape. Implementations whose shape is a compile-time
    /// constant (generated models) let the solver's loops be specialized.
    fn shape(&self) -> Shape;
    /// The cost of stage `k`.
    fn cost(&self, k: usize) -> StageCost<'_>;
    /// How many constraints stage `k` has.
    fn count(&self, k: usize) -> usize;
    /// Writes the values `c_{k,i}(x, u)` into `c` and their gradients into
    /// the rows of `jac`. At stage N, `u` is empty. With `refresh` false
    /// the rows that [`Stages::constant_row`] names may be left as they
    /// are: the solver passes the same `jac` back, and the first
    /// evaluation of every solve refreshes them.
    fn eval(
        &mut self,
        k: usize,
        x: &[f64],
        u: &[f64],
        c: &mut [f64],
        jac: &mut [f64],
        refresh: bool,
    );
    /// Whether row `i` of stage `k` has the same gradient at every iterate
    /// of a solve (an affine constraint, or a tangent halfspace fixed for
    /// the solve). Such rows are written and scanned once per solve, not
    /// once per iteration. The default names none.
    #[inline(always)]
    fn constant_row(&self, _k: usize, _i: usize) -> bool {
        false
    }
    /// The level `ℓ` if row `i` of stage `k` is an ellipsoid's,
    /// `‖x − x̄‖²_P − ℓ` with `P` positive definite and its gradient `2P(x − x̄)`.
    /// An infeasibility certificate (`ipm::farkas`) then bounds the row by
    /// the ellipsoid's support function, which its tangent far
    /// underestimates. The default names none.
    #[inline(always)]
    fn ellipsoid_level(&self, _k: usize, _i: usize) -> Option<f64> {
        None
    }
    /// Adds `Σ_i w_i ∇²_x c_{k,i}(x)` to the nx × nx matrix `hxx`;
    /// constraints must be linear in `u`.
    fn add_hessian(&mut self, k: usize, x: &[f64], w: &[f64], hxx: &mut [f64]);
}

/// Solver settings; defaults in [`Settings::default`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Iteration cap. Default 40.
    pub max_iter: usize,
    /// Relative tolerance on the primal and dual residuals. Default 1e-8:
    /// a solution may violate a constraint by up to `tol · (1 + max |c|)`,
    /// which the controller's tightening margins absorb.
    pub tol: f64,
    /// Tolerance on the duality gap `(s·z)` relative to `1 + |objective|`,
    /// which bounds the objective's distance from the optimum. Default 1e-7.
    pub gap_tol: f64,
    /// Whether a solve without a warm start takes separate primal and dual
    /// step lengths. Default `true`: a cold start's first steps are
    /// otherwise cut to a thousandth by the duals of the bounds its inputs
    /// leave (`predictor_corrector` in this module says why). Warm starts
    /// always take one step for both.
    pub split_cold: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            max_iter: 40,
            tol: 1e-8,
            gap_tol: 1e-7,
            split_cold: true,
        }
    }
}

/// How a solve ended, as a value (Clarabel's `SolverStatus` habit): a
/// caller reads a plan only from [`Termination::Converged`], and tells a
/// proof that no plan exists from a sign of one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// The residuals and the duality gap met their tolerances.
    Converged,
    /// The duals prove that no input sequence in the box satisfies the
    /// constraints as posed (`farkas`): the subproblem has no plan.
    ProvedInfeasible,
    /// A dual grew past a million times the cost's scale, far beyond any
    /// feasible problem's optimum: a strong sign, not a proof, that the
    /// subproblem has no plan.
    DualsDiverged,
    /// `Settings::max_iter` iterations without converging.
    IterationCap,
    /// The data did not fit the work areas, or a residual, a factorization
    /// or a direction was not finite.
    NumericalFailure,
}

impl Termination {
    /// Whether the solve stopped because the constraints cannot all hold,
    /// proved or signalled by diverging duals. Either way the caller only
    /// loses a plan it could not have had.
    pub fn no_feasible_point(self) -> bool {
        matches!(
            self,
            Termination::ProvedInfeasible | Termination::DualsDiverged
        )
    }
}

/// How a solve ended, the iterations it took, and the objective at its
/// last iterate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Why the solve stopped.
    pub termination: Termination,
    /// Iterations taken.
    pub iterations: usize,
    /// The objective at the final iterate, constants included (infinite
    /// after a [`Termination::NumericalFailure`]).
    pub objective: f64,
}

impl Outcome {
    /// Whether the tolerances were met.
    pub fn converged(&self) -> bool {
        self.termination == Termination::Converged
    }
}

/// The problem's sizes: states, inputs, horizon, and the most general
/// constraints any solve will have over all stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    /// States.
    pub nx: usize,
    /// Inputs.
    pub nu: usize,
    /// Horizon N.
    pub n: usize,
    /// General constraints, summed over the stages.
    pub p: usize,
    /// The states the dynamics act on: `A` is zero outside its leading
    /// `na × na` block (`na = nx` in general). The controller's state
    /// carries the previous input, which nothing multiplies, so its `A` has
    /// this structure and the Riccati products skip the zeros.
    pub na: usize,
}

/// The solver's scratch memory: one caller-provided slice, carved into
/// named areas (the `layout` module's `View`) at the start of every solve.
pub struct Work<'a> {
    s: Shape,
    /// The constraints of the last solve; they fix where the areas lie.
    p: usize,
    buf: &'a mut [f64],
}

impl<'a> Work<'a> {
    /// Takes `buf`, which must hold [`work_len`]`(shape)` floats, as the
    /// scratch memory for problems of this shape.
    #[inline(always)]
    pub fn new(buf: &'a mut [f64], s: Shape) -> Option<Self> {
        if buf.len() < work_len(s) {
            return None;
        }
        Some(Work { s, p: 0, buf })
    }

    /// The constraint values `c_{k,i}` at the last evaluation, stage by
    /// stage in the order of [`Stages::count`].
    #[inline(always)]
    pub fn constraint_values(&self) -> &[f64] {
        self.area(View::at(self.sizes()).c)
    }

    /// The states `x_0 … x_N` of the last iterate's rollout.
    #[inline(always)]
    pub fn states(&self) -> &[f64] {
        self.area(View::at(self.sizes()).xs)
    }

    /// The slacks, duals and bound duals the last solve ended with, to
    /// warm-start a later solve of a similar problem ([`solve`]'s `start`).
    #[inline(always)]
    pub fn duals(&self) -> Duals<'_> {
        let at = View::at(self.sizes());
        Duals {
            s: self.area(at.sl),
            z: self.area(at.z),
            zb: self.area(at.zb),
        }
    }

    /// The sizes of the last solve, which fix where its areas lie.
    #[inline(always)]
    fn sizes(&self) -> SolveSizes {
        SolveSizes::of(self.s, self.p)
    }

    /// One area of the last solve, or empty.
    #[inline(always)]
    fn area(&self, range: core::ops::Range<usize>) -> &[f64] {
        self.buf.get(range).unwrap_or(&[])
    }
}

/// Slacks `s` and duals `z` of the general constraints (one per
/// constraint, in the order of [`Stages::count`]) and the duals `zb` of the
/// input bounds (the lower bounds of every input entry, then the upper).
#[derive(Debug, Clone, Copy)]
pub struct Duals<'a> {
    /// Slacks, `p` of them.
    pub s: &'a [f64],
    /// Constraint duals, `p`.
    pub z: &'a [f64],
    /// Bound duals, `2·N·nu`.
    pub zb: &'a [f64],
}

/// The least slack and dual a warm start keeps: an interior point needs its
/// start inside the cone, and an optimum's inactive duals and active slacks
/// are near zero.
///
/// A larger floor puts the start's complementarity `μ` near the floor however
/// close the shifted plan is to the new optimum, and the solve spends its
/// first iterations only bringing `μ` back down; smaller ones gain nothing
/// more (commit ab163c7 has the measurements).
pub const WARM_FLOOR: f64 = 1e-5;

/// An iteration whose primal residual is above this fraction of the last
/// one's has stalled, and the duals are checked for a certificate that the
/// problem is infeasible (`farkas`). A feasible solve past its first short
/// steps cuts the residual by far more per iteration.
const STALL: f64 = 0.5;

impl<'a> Dynamics<'a> {
    /// The matrices cut to exactly the shape's sizes (`n` stages when
    /// varying), if they are that long.
    #[inline(always)]
    fn fit<const V: bool>(&self, nx: usize, nu: usize, n: usize) -> Option<Dynamics<'a>> {
        let stages = if V { n } else { 1 };
        Some(Dynamics {
            a: self.a.get(..stages * nx * nx)?,
            b: self.b.get(..stages * nx * nu)?,
            c: self.c.get(..stages * nx)?,
            varying: V,
        })
    }

    /// The dynamics of stage `k` (the map from `x_k` to `x_{k+1}`): the same
    /// matrices at every stage unless varying. `None` past the end.
    #[inline(always)]
    pub fn at<const V: bool>(&self, k: usize, nx: usize, nu: usize) -> Option<Dynamics<'a>> {
        if !V {
            return Some(*self);
        }
        Some(Dynamics {
            a: self.a.get(k * nx * nx..(k + 1) * nx * nx)?,
            b: self.b.get(k * nx * nu..(k + 1) * nx * nu)?,
            c: self.c.get(k * nx..(k + 1) * nx)?,
            varying: false,
        })
    }
}

impl<'a> StageCost<'a> {
    /// The cost cut to exactly the shape's sizes, if it is that long; at
    /// the last stage (`last`) the input terms are empty.
    #[inline(always)]
    fn fit(&self, nx: usize, nu: usize, last: bool) -> Option<StageCost<'a>> {
        let (m, r, rv) = if last {
            (&[][..], &[][..], &[][..])
        } else {
            (
                self.m.get(..nx * nu)?,
                self.r.get(..nu * nu)?,
                self.rv.get(..nu)?,
            )
        };
        Some(StageCost {
            q: self.q.get(..nx * nx)?,
            m,
            r,
            qv: self.qv.get(..nx)?,
            rv,
            constant: self.constant,
        })
    }
}

/// The cost of stage `k`, cut to the shape (see [`StageCost::fit`]).
#[inline(always)]
fn cost_of<P: Stages>(prob: &P, s: Shape, k: usize) -> Option<StageCost<'_>> {
    prob.cost(k).fit(s.nx, s.nu, k >= s.n)
}

/// `x·y` over the first `n` entries.
#[inline(always)]
fn dot_n(x: &[f64], y: &[f64], n: usize) -> f64 {
    let mut acc = 0.0;
    for (a, b) in x.iter().zip(y).take(n) {
        acc += a * b;
    }
    acc
}

/// Total constraints of the problem, or `None` if more than the work holds.
#[inline(always)]
fn total<P: Stages>(prob: &P, s: Shape) -> Option<usize> {
    let mut p = 0;
    for k in 0..=s.n {
        p += prob.count(k);
    }
    (p <= s.p).then_some(p)
}

/// The constraints of stage `k` start at `off`; `off + count` is clamped to
/// `p` so that indexing below `p` needs no further check.
#[inline(always)]
fn stage_range(off: usize, count: usize, p: usize) -> core::ops::Range<usize> {
    off.min(p)..(off + count).min(p)
}

/// Row `i` of the constraint Jacobian, split into its state part (`nx`
/// long) and its input part (`nu` long); `None` if `i` is out of range (it
/// never is: the solve carved `jac` for every row). The exact lengths let
/// the products below unroll.
#[inline(always)]
fn jac_row(jac: &[f64], i: usize, nx: usize, nu: usize) -> Option<(&[f64], &[f64])> {
    let nw = nx + nu;
    jac.get(i * nw..(i + 1) * nw)?.split_at_checked(nx)
}

/// From this many states on, rows with a single nonzero state entry (state
/// bounds) are used through that entry alone (`View::one`). Below it the
/// scan that finds them costs more than the dense rows it saves: with the
/// branch-free scan and the column stored as bits ([`single_code`]) the
/// double integrator (4 states) gains 4.7 % of its instructions and the
/// quadrotor 9 % (commit 221a644).
const SINGLE_FROM: usize = 4;

/// Whether a shape uses its single-nonzero rows ([`SINGLE_FROM`]).
#[inline(always)]
const fn uses_single(s: Shape) -> bool {
    s.nx >= SINGLE_FROM
}

/// The column of row `i`'s only nonzero, if it has exactly one and that
/// lies in the state part (see `View::one`), and the shape uses them
/// ([`uses_single`]). Using it instead of the dense row gives the same
/// numbers: the skipped terms are products with exact zeros.
#[inline(always)]
fn single(s: Shape, one: &[f64], i: usize) -> Option<usize> {
    if !uses_single(s) {
        return None;
    }
    single_decode(*one.get(i)?, s.nx)
}

/// The column a [`single_code`] names, if it is one of `nx` columns.
#[inline(always)]
fn single_decode(code: f64, nx: usize) -> Option<usize> {
    let c = code.to_bits();
    if c < nx as u64 {
        Some(c as usize)
    } else {
        None
    }
}

/// How `View::one` stores a row's single column: the column's bits in the
/// area's `f64`, so that reading it back is a move, not a float-to-integer
/// conversion (which saturates, and cost the quadrotor 6 % of its
/// instructions on the solver's every pass over the rows). The value is
/// never used as a number.
#[inline(always)]
const fn single_code(col: Option<usize>) -> f64 {
    match col {
        Some(c) => f64::from_bits(c as u64),
        None => f64::from_bits(u64::MAX),
    }
}

/// One problem for [`solve`]: the dynamics, the stages (costs and
/// constraints), the initial state and the input bounds of every stage.
pub struct Problem<'a, P: Stages> {
    /// `x_{k+1} = A x_k + B u_k + c`.
    pub dynamics: Dynamics<'a>,
    /// Costs and constraints, stage by stage.
    pub stages: &'a mut P,
    /// `x_0`.
    pub x0: &'a [f64],
    /// Lower bounds of `U = (u_0, …, u_{N−1})`.
    pub lo: &'a [f64],
    /// Upper bounds of `U`.
    pub hi: &'a [f64],
}

/// Solves from the starting inputs `u` (overwritten by the solution); the
/// solution's states are then in [`Work::states`]. With `start`, the
/// slacks and duals start from it (floored at [`WARM_FLOOR`]) instead of
/// from scratch, if its lengths fit this problem.
#[inline(always)]
pub fn solve<P: Stages>(
    problem: Problem<'_, P>,
    w: &mut Work<'_>,
    u: &mut [f64],
    settings: &Settings,
    start: Option<Duals<'_>>,
) -> Outcome {
    // One instantiation per kind of dynamics, so a linear model's loops see
    // one stage's matrices of known length and pay nothing for per-stage
    // dynamics. For a generated model `varying` is a constant and only one
    // instantiation is kept.
    if problem.dynamics.varying {
        solve_with::<P, true>(problem, w, u, settings, start)
    } else {
        solve_with::<P, false>(problem, w, u, settings, start)
    }
}

fn solve_with<P: Stages, const V: bool>(
    problem: Problem<'_, P>,
    w: &mut Work<'_>,
    u: &mut [f64],
    settings: &Settings,
    start: Option<Duals<'_>>,
) -> Outcome {
    let Problem {
        dynamics,
        stages: prob,
        x0,
        lo,
        hi,
    } = problem;
    let failed = |iterations| Outcome {
        termination: Termination::NumericalFailure,
        iterations,
        objective: f64::INFINITY,
    };
    let s = prob.shape();
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    if nx == 0 || nu == 0 || s.na > nx || nx != w.s.nx || nu != w.s.nu || n != w.s.n || s.p > w.s.p
    {
        return failed(0);
    }
    let nv = n * nu;
    let nb = 2 * nv;
    let Some(p) = total(prob, s) else {
        return failed(0);
    };
    // Every input cut to the length the shape says, so that no access
    // below can fail.
    let (Some(x0), Some(lo), Some(hi), Some(u), Some(dy)) = (
        x0.get(..nx),
        lo.get(..nv),
        hi.get(..nv),
        u.get_mut(..nv),
        dynamics.fit::<V>(nx, nu, n),
    ) else {
        return failed(0);
    };
    w.p = p;
    let Some((mut v, _)) = View::carve(w.buf, SolveSizes::of(s, p)) else {
        return failed(0);
    };
    // The written-out products, when these are their dynamics (checked
    // entry by entry: a few comparisons per solve).
    let written = !V && P::Kernels::WRITTEN && P::Kernels::matches(dy.a, dy.b, dy.c);
    let w = &mut v;
    // One pattern for every stage of time-invariant dynamics; varying ones
    // get theirs stage by stage in the factorization.
    if pattern::sparse(s) && !V {
        pattern::build(dy.a, dy.b, s, w.mar, w.mac, w.mbr, w.mbc);
    }
    interior_inputs(u, lo, hi);
    if !evaluate::<P, V>(&dy, prob, s, x0, u, w, written, true) {
        return failed(0);
    }
    // A cold start takes separate primal and dual steps
    // (`Settings::split_cold`, `predictor_corrector`).
    let split = !start_slacks_and_duals(w, start, u, lo, hi) && settings.split_cold;
    let gscale = 1.0 + cost_scale(prob, s);
    let mut it = 0;
    let mut last_pres = f64::INFINITY;
    loop {
        // The first iteration's inputs are the start's, whose rollout and
        // constraints were just evaluated; later ones re-evaluate all but
        // the constant Jacobian rows.
        if it > 0 && !evaluate::<P, V>(&dy, prob, s, x0, u, w, written, false) {
            return failed(it);
        }
        // The Lagrangian's stage gradients, which the Newton system's
        // right-hand side starts from.
        if !stage_gradients(prob, s, w, u) {
            return failed(it);
        }
        primal_residuals(w, u, lo, hi);
        let mu = (dot(w.sl, w.z) + dot(w.sb, w.zb)) / (p + nb) as f64;
        // `amax` returns NaN if any entry is NaN (and `max` would drop it).
        let (pres_c, pres_b) = (amax(w.rp), amax(w.rpb));
        if !mu.is_finite() || !pres_c.is_finite() || !pres_b.is_finite() {
            return failed(it);
        }
        let pres = pres_c.max(pres_b);
        match converged::<P, V>(
            &dy,
            prob,
            s,
            w,
            u,
            settings,
            mu,
            pres,
            gscale,
            p + nb,
            written,
        ) {
            None => return failed(it),
            Some(true) => {
                return Outcome {
                    termination: Termination::Converged,
                    iterations: it,
                    objective: objective(prob, s, w.xs, u),
                };
            }
            Some(false) => {}
        }
        let stop =
            stop_reason::<P, V>(&dy, prob, s, w, u, lo, hi, gscale, pres, last_pres, written)
                .or((it >= settings.max_iter).then_some(Termination::IterationCap));
        if let Some(termination) = stop {
            return Outcome {
                termination,
                iterations: it,
                objective: objective(prob, s, w.xs, u),
            };
        }
        last_pres = pres;
        it += 1;
        reciprocals(w.sl, w.z, w.is, w.zs, w.iz);
        reciprocals(w.sb, w.zb, w.isb, w.zsb, w.izb);
        if !factor::<P, V>(&dy, prob, s, w, p, written) {
            return failed(it);
        }
        let Some(step) = predictor_corrector::<P, V>(&dy, prob, s, w, p, mu, split, written) else {
            return failed(it);
        };
        take_step(w, u, step);
    }
}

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

use crate::dense::{amax, cholesky, cholesky_solve, dot};

/// The linear dynamics `x_{k+1} = A x_k + B u_k + c` (row-major).
#[derive(Debug, Clone, Copy)]
pub struct Dynamics<'a> {
    /// `A`, nx × nx.
    pub a: &'a [f64],
    /// `B`, nx × nu.
    pub b: &'a [f64],
    /// `c`, nx.
    pub c: &'a [f64],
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
    /// The problem's shape. Implementations whose shape is a compile-time
    /// constant (generated models) let the solver's loops be specialized.
    fn shape(&self) -> Shape;
    /// The cost of stage `k`.
    fn cost(&self, k: usize) -> StageCost<'_>;
    /// How many constraints stage `k` has.
    fn count(&self, k: usize) -> usize;
    /// Writes the values `c_{k,i}(x, u)` into `c` and their gradients into
    /// the rows of `jac`. At stage N, `u` is empty.
    fn eval(&mut self, k: usize, x: &[f64], u: &[f64], c: &mut [f64], jac: &mut [f64]);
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
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            max_iter: 40,
            tol: 1e-8,
            gap_tol: 1e-7,
        }
    }
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Whether the tolerances were met.
    pub converged: bool,
    /// Iterations taken.
    pub iterations: usize,
    /// The objective at the final iterate, constants included.
    pub objective: f64,
    /// Whether the solve stopped because a dual exploded: the sign that the
    /// constraints cannot all hold (a hint, like everything here).
    pub infeasible: bool,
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

/// Floats of scratch memory for a problem of this shape.
pub const fn work_len(s: Shape) -> usize {
    let (nx, nu, n, p) = (s.nx, s.nu, s.n, s.p);
    let nw = nx + nu;
    let nv = n * nu;
    p * nw + 13 * p // constraints: jac, c, s, z, rp, rc, ds, dz, dsa, dza, jdu, 1/s, z/s, 1/z
        + 20 * nv // bounds (10 × 2nv)
        + 5 * nv // du, rd, gu, gu0, kk
        + 4 * (n + 1) * nx // xs, dxs, gx, gx0
        + n * (nu * nx + nu * nu) // K_k and the factor of R̃uu_k
        + 4 * nx * nx + 3 * nx * nu + 2 * nu * nu + 2 * nx // Riccati scratch
}

/// The solver's scratch memory: one caller-provided slice, carved into
/// named areas ([`View`]) at the start of every solve.
pub struct Work<'a> {
    s: Shape,
    /// The constraints of the last solve; they fix where the areas lie.
    p: usize,
    buf: &'a mut [f64],
}

/// Splits exactly `len` floats off the front of `buf`, or `None` if fewer
/// are left.
#[inline(always)]
pub fn cut<'a>(buf: &mut &'a mut [f64], len: usize) -> Option<&'a mut [f64]> {
    let (head, tail) = core::mem::take(buf).split_at_mut_checked(len)?;
    *buf = tail;
    Some(head)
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
        self.buf.get(..self.p).unwrap_or(&[])
    }

    /// The states `x_0 … x_N` of the last iterate's rollout.
    #[inline(always)]
    pub fn states(&self) -> &[f64] {
        let len = (self.s.n + 1) * self.s.nx;
        self.buf.get(self.p..self.p + len).unwrap_or(&[])
    }

    /// The slacks, duals and bound duals the last solve ended with, to
    /// warm-start a later solve of a similar problem ([`solve`]'s `start`).
    #[inline(always)]
    pub fn duals(&self) -> Duals<'_> {
        let (p, nb) = (self.p, 2 * self.s.n * self.s.nu);
        let at = p + (self.s.n + 1) * self.s.nx;
        let area = |from: usize, len: usize| self.buf.get(from..from + len).unwrap_or(&[]);
        Duals {
            s: area(at, p),
            z: area(at + p, p),
            zb: area(at + 2 * p, nb),
        }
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
/// start well inside the cone, and an optimum's inactive duals and active
/// slacks are near zero.
pub const WARM_FLOOR: f64 = 1e-3;

/// The work areas of one solve, each exactly as long as the shape says.
/// Carving them at the start of the solve lets the compiler see every
/// length: with a compile-time shape (generated models) the index checks
/// in the loops below fold away, so the step path has no panic in it.
struct View<'a> {
    // `c`, `xs`, `sl`, `z` and `zb` come first, where [`Work`] finds them
    // after the solve.
    c: &'a mut [f64],
    xs: &'a mut [f64],
    sl: &'a mut [f64],
    z: &'a mut [f64],
    zb: &'a mut [f64],
    jac: &'a mut [f64],
    rp: &'a mut [f64],
    rc: &'a mut [f64],
    ds: &'a mut [f64],
    dz: &'a mut [f64],
    dsa: &'a mut [f64],
    dza: &'a mut [f64],
    jdu: &'a mut [f64],
    // `1/s`, `z/s` and `1/z`, computed once per iteration: the Newton
    // system and both directions need them, and a division costs several
    // multiplications' time.
    is: &'a mut [f64],
    zs: &'a mut [f64],
    iz: &'a mut [f64],
    // Bounds: index k is the lower bound of input entry k, nv + k the upper.
    sb: &'a mut [f64],
    rpb: &'a mut [f64],
    rcb: &'a mut [f64],
    dsb: &'a mut [f64],
    dzb: &'a mut [f64],
    dsba: &'a mut [f64],
    isb: &'a mut [f64],
    zsb: &'a mut [f64],
    izb: &'a mut [f64],
    du: &'a mut [f64],
    rd: &'a mut [f64],
    gu: &'a mut [f64],
    kk: &'a mut [f64],
    gu0: &'a mut [f64],
    dxs: &'a mut [f64],
    gx: &'a mut [f64],
    gx0: &'a mut [f64],
    gain: &'a mut [f64],
    ruu: &'a mut [f64],
    pm: &'a mut [f64],
    pa: &'a mut [f64],
    qt: &'a mut [f64],
    pn: &'a mut [f64],
    pb: &'a mut [f64],
    mt: &'a mut [f64],
    rux: &'a mut [f64],
    rt: &'a mut [f64],
    diag: &'a mut [f64],
    v1: &'a mut [f64],
    v2: &'a mut [f64],
}

impl<'a> View<'a> {
    /// The areas for `p` constraints (at most the shape's), or `None` if
    /// `buf` is too short.
    #[inline(always)]
    fn carve(buf: &'a mut [f64], s: Shape, p: usize) -> Option<Self> {
        let (nx, nu, n) = (s.nx, s.nu, s.n);
        let (nw, nv) = (nx + nu, n * nu);
        let mut b = buf;
        Some(View {
            c: cut(&mut b, p)?,
            xs: cut(&mut b, (n + 1) * nx)?,
            sl: cut(&mut b, p)?,
            z: cut(&mut b, p)?,
            zb: cut(&mut b, 2 * nv)?,
            jac: cut(&mut b, p * nw)?,
            rp: cut(&mut b, p)?,
            rc: cut(&mut b, p)?,
            ds: cut(&mut b, p)?,
            dz: cut(&mut b, p)?,
            dsa: cut(&mut b, p)?,
            dza: cut(&mut b, p)?,
            jdu: cut(&mut b, p)?,
            is: cut(&mut b, p)?,
            zs: cut(&mut b, p)?,
            iz: cut(&mut b, p)?,
            sb: cut(&mut b, 2 * nv)?,
            rpb: cut(&mut b, 2 * nv)?,
            rcb: cut(&mut b, 2 * nv)?,
            dsb: cut(&mut b, 2 * nv)?,
            dzb: cut(&mut b, 2 * nv)?,
            dsba: cut(&mut b, 2 * nv)?,
            isb: cut(&mut b, 2 * nv)?,
            zsb: cut(&mut b, 2 * nv)?,
            izb: cut(&mut b, 2 * nv)?,
            du: cut(&mut b, nv)?,
            rd: cut(&mut b, nv)?,
            gu: cut(&mut b, nv)?,
            kk: cut(&mut b, nv)?,
            gu0: cut(&mut b, nv)?,
            dxs: cut(&mut b, (n + 1) * nx)?,
            gx: cut(&mut b, (n + 1) * nx)?,
            gx0: cut(&mut b, (n + 1) * nx)?,
            gain: cut(&mut b, n * nu * nx)?,
            ruu: cut(&mut b, n * nu * nu)?,
            pm: cut(&mut b, nx * nx)?,
            pa: cut(&mut b, nx * nx)?,
            qt: cut(&mut b, nx * nx)?,
            pn: cut(&mut b, nx * nx)?,
            pb: cut(&mut b, nx * nu)?,
            mt: cut(&mut b, nx * nu)?,
            rux: cut(&mut b, nu * nx)?,
            rt: cut(&mut b, nu * nu)?,
            diag: cut(&mut b, nu * nu)?,
            v1: cut(&mut b, nx)?,
            v2: cut(&mut b, nx)?,
        })
    }
}

impl<'a> Dynamics<'a> {
    /// The matrices cut to exactly the shape's sizes, if they are that long.
    #[inline(always)]
    fn fit(&self, nx: usize, nu: usize) -> Option<Dynamics<'a>> {
        Some(Dynamics {
            a: self.a.get(..nx * nx)?,
            b: self.b.get(..nx * nu)?,
            c: self.c.get(..nx)?,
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

/// The largest step in `(0, 1]` keeping `s + α ds ≥ 0` and `z + α dz ≥ 0`
/// (one pass over both pairs).
#[inline(always)]
fn max_step(s: &[f64], ds: &[f64], z: &[f64], dz: &[f64]) -> f64 {
    let mut a = 1.0f64;
    for (((s, ds), z), dz) in s.iter().zip(ds).zip(z).zip(dz) {
        if *ds < 0.0 {
            let t = -s / ds;
            if t < a {
                a = t;
            }
        }
        if *dz < 0.0 {
            let t = -z / dz;
            if t < a {
                a = t;
            }
        }
    }
    a
}

/// `(s + α ds)·(z + α dz)`: the complementarity after a step of `α`.
#[inline(always)]
fn gap_after(s: &[f64], ds: &[f64], z: &[f64], dz: &[f64], alpha: f64) -> f64 {
    let mut acc = 0.0;
    for (((s, ds), z), dz) in s.iter().zip(ds).zip(z).zip(dz) {
        acc += (s + alpha * ds) * (z + alpha * dz);
    }
    acc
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

/// Solves from the starting inputs `u` (overwritten by the solution), with
/// `x0` the initial state; the solution's states are then in
/// [`Work::states`]. With `start`, the slacks and duals start from it
/// (floored at [`WARM_FLOOR`]) instead of from scratch, if its lengths fit
/// this problem.
#[allow(clippy::too_many_arguments)]
pub fn solve<P: Stages>(
    dynamics: &Dynamics<'_>,
    prob: &mut P,
    x0: &[f64],
    lo: &[f64],
    hi: &[f64],
    w: &mut Work<'_>,
    u: &mut [f64],
    settings: &Settings,
    start: Option<Duals<'_>>,
) -> Outcome {
    let failed = |iterations| Outcome {
        converged: false,
        iterations,
        objective: f64::INFINITY,
        infeasible: false,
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
        dynamics.fit(nx, nu),
    ) else {
        return failed(0);
    };
    w.p = p;
    let Some(mut v) = View::carve(w.buf, s, p) else {
        return failed(0);
    };
    let w = &mut v;
    // Start strictly inside the bounds, and with slacks that make the
    // general constraints feasible; the duals start at one.
    for ((u, lo), hi) in u.iter_mut().zip(lo).zip(hi) {
        let width = hi - lo;
        *u = if u.is_finite() {
            u.max(lo + 1e-3 * width).min(hi - 1e-3 * width)
        } else {
            0.5 * (lo + hi)
        };
    }
    rollout(&dy, s, x0, u, w.xs);
    if !eval_all(prob, s, w.xs, u, w.c, w.jac) {
        return failed(0);
    }
    match start {
        Some(d) if d.s.len() == p && d.z.len() == p && d.zb.len() == nb => {
            // Keep the slack at least as large as the constraint's room, so
            // a start that became infeasible is not made worse.
            let floor = |v: f64| {
                if v.is_finite() {
                    v.max(WARM_FLOOR)
                } else {
                    1.0
                }
            };
            for ((((sl, z), c), s0), z0) in
                w.sl.iter_mut()
                    .zip(w.z.iter_mut())
                    .zip(w.c.iter())
                    .zip(d.s)
                    .zip(d.z)
            {
                *sl = floor(*s0).max(if c.is_finite() { -c } else { 1.0 });
                *z = floor(*z0);
            }
            for (zb, z0) in w.zb.iter_mut().zip(d.zb) {
                *zb = floor(*z0);
            }
        }
        _ => {
            for ((sl, z), c) in w.sl.iter_mut().zip(w.z.iter_mut()).zip(w.c.iter()) {
                *sl = if c.is_finite() { (-c).max(1e-2) } else { 1.0 };
                *z = 1.0;
            }
            w.zb.fill(1.0);
        }
    }
    {
        let (sl, sh) = w.sb.split_at_mut(nv.min(nb));
        for ((((sl, sh), u), lo), hi) in sl.iter_mut().zip(sh).zip(u.iter()).zip(lo).zip(hi) {
            *sl = u - lo;
            *sh = hi - u;
        }
    }
    let gscale = 1.0 + cost_scale(prob, s);
    let mut it = 0;
    loop {
        rollout(&dy, s, x0, u, w.xs);
        if !eval_all(prob, s, w.xs, u, w.c, w.jac) {
            return failed(it);
        }
        // Dual residual: the gradient of the Lagrangian in the inputs.
        if !stage_gradients(prob, s, w, u) {
            return failed(it);
        }
        adjoint(&dy, s, w.gx0, w.gu0, w.rd, w.v1, w.v2);
        for ((rp, c), sl) in w.rp.iter_mut().zip(w.c.iter()).zip(w.sl.iter()) {
            *rp = c + sl;
        }
        {
            let (rl, rh) = w.rpb.split_at_mut(nv.min(nb));
            let (sl, sh) = w.sb.split_at(nv.min(nb));
            for (((((rl, rh), sl), sh), u), (lo, hi)) in rl
                .iter_mut()
                .zip(rh)
                .zip(sl)
                .zip(sh)
                .zip(u.iter())
                .zip(lo.iter().zip(hi))
            {
                *rl = lo - u + sl;
                *rh = u - hi + sh;
            }
        }
        let mu = (dot(w.sl, w.z) + dot(w.sb, w.zb)) / (p + nb) as f64;
        // `amax` returns NaN if any entry is NaN.
        let dres = amax(w.rd);
        if !mu.is_finite() || !dres.is_finite() {
            return failed(it);
        }
        let pres = amax(w.rp).max(amax(w.rpb));
        // Converged: small residuals, and a duality gap small next to the
        // objective (the objective is only evaluated once the residuals
        // pass).
        if dres <= settings.tol * gscale
            && pres <= settings.tol * (1.0 + amax(w.c))
            && (p + nb) as f64 * mu <= settings.gap_tol * (1.0 + objective(prob, s, w.xs, u).abs())
        {
            return Outcome {
                converged: true,
                iterations: it,
                objective: objective(prob, s, w.xs, u),
                infeasible: false,
            };
        }
        // Duals that explode mean the constraints cannot all hold. At an
        // optimum they balance the cost's gradient, so a million times its
        // scale is far beyond any feasible problem's; stopping there spares
        // infeasible subproblems (sets that cannot be reached) most of their
        // iterations. A false stop only costs a plan: verification decides.
        let dual_cap = 1e6 * gscale;
        let exploded = amax(w.z) > dual_cap || amax(w.zb) > dual_cap;
        if it >= settings.max_iter || exploded {
            return Outcome {
                converged: false,
                iterations: it,
                objective: objective(prob, s, w.xs, u),
                infeasible: exploded,
            };
        }
        it += 1;
        reciprocals(w.sl, w.z, w.is, w.zs, w.iz);
        reciprocals(w.sb, w.zb, w.isb, w.zsb, w.izb);
        if !factor(&dy, prob, s, w, p) {
            return failed(it);
        }

        // Predictor: rc = s∘z.
        for ((rc, sl), z) in w.rc.iter_mut().zip(w.sl.iter()).zip(w.z.iter()) {
            *rc = sl * z;
        }
        for ((rc, sb), zb) in w.rcb.iter_mut().zip(w.sb.iter()).zip(w.zb.iter()) {
            *rc = sb * zb;
        }
        if !direction(&dy, prob, s, w, p) {
            return failed(it);
        }
        let alpha = max_step(w.sl, w.ds, w.z, w.dz).min(max_step(w.sb, w.dsb, w.zb, w.dzb));
        let mu_aff = (gap_after(w.sl, w.ds, w.z, w.dz, alpha)
            + gap_after(w.sb, w.dsb, w.zb, w.dzb, alpha))
            / (p + nb) as f64;
        let ratio = (mu_aff / mu).clamp(0.0, 1.0);
        let sigma = ratio * ratio * ratio;

        // Corrector: rc = s∘z + Δs_aff∘Δz_aff − σμ.
        w.dsa.copy_from_slice(w.ds);
        w.dza.copy_from_slice(w.dz);
        w.dsba.copy_from_slice(w.dsb);
        for ((((rc, sl), z), dsa), dza) in
            w.rc.iter_mut()
                .zip(w.sl.iter())
                .zip(w.z.iter())
                .zip(w.dsa.iter())
                .zip(w.dza.iter())
        {
            *rc = sl * z + dsa * dza - sigma * mu;
        }
        // dzb still holds the affine direction here.
        for ((((rc, sb), zb), dsba), dzb) in w
            .rcb
            .iter_mut()
            .zip(w.sb.iter())
            .zip(w.zb.iter())
            .zip(w.dsba.iter())
            .zip(w.dzb.iter())
        {
            *rc = sb * zb + dsba * dzb - sigma * mu;
        }
        if !direction(&dy, prob, s, w, p) {
            return failed(it);
        }
        let step = (0.99 * max_step(w.sl, w.ds, w.z, w.dz).min(max_step(w.sb, w.dsb, w.zb, w.dzb)))
            .min(1.0);
        for (u, du) in u.iter_mut().zip(w.du.iter()) {
            *u += step * du;
        }
        for (((sl, z), ds), dz) in
            w.sl.iter_mut()
                .zip(w.z.iter_mut())
                .zip(w.ds.iter())
                .zip(w.dz.iter())
        {
            *sl = (*sl + step * ds).max(1e-300);
            *z = (*z + step * dz).max(1e-300);
        }
        for (((sb, zb), dsb), dzb) in
            w.sb.iter_mut()
                .zip(w.zb.iter_mut())
                .zip(w.dsb.iter())
                .zip(w.dzb.iter())
        {
            *sb = (*sb + step * dsb).max(1e-300);
            *zb = (*zb + step * dzb).max(1e-300);
        }
    }
}

/// `is = 1/s`, `zs = z/s`, `iz = 1/z`, entry by entry.
#[inline(always)]
fn reciprocals(s: &[f64], z: &[f64], is: &mut [f64], zs: &mut [f64], iz: &mut [f64]) {
    for ((((s, z), is), zs), iz) in s
        .iter()
        .zip(z)
        .zip(is.iter_mut())
        .zip(zs.iter_mut())
        .zip(iz.iter_mut())
    {
        *is = 1.0 / s;
        *zs = z * *is;
        *iz = 1.0 / z;
    }
}

/// `x_0 = x0`, `x_{k+1} = A x_k + B u_k + c`, for as many stages as `xs`
/// and `u` hold.
#[inline(always)]
pub fn rollout(dy: &Dynamics<'_>, s: Shape, x0: &[f64], u: &[f64], xs: &mut [f64]) {
    let (nx, nu) = (s.nx, s.nu);
    if nx == 0 || nu == 0 {
        return;
    }
    let mut states = xs.chunks_exact_mut(nx);
    let Some(mut prev) = states.next() else {
        return;
    };
    for (p, x) in prev.iter_mut().zip(x0) {
        *p = *x;
    }
    // One stage at a time, not zipped (see `direction`).
    let mut inputs = u.chunks_exact(nu);
    for next in states.take(s.n) {
        let Some(uk) = inputs.next() else {
            return;
        };
        for (i, (((xi, a), b), c)) in next
            .iter_mut()
            .zip(dy.a.chunks_exact(nx))
            .zip(dy.b.chunks_exact(nu))
            .zip(dy.c)
            .enumerate()
        {
            let ax = if i < s.na { dot_n(a, prev, s.na) } else { 0.0 };
            *xi = c + ax + dot(b, uk);
        }
        prev = next;
    }
}

/// Evaluates every stage's constraints; `false` if the stages' counts do
/// not fit the areas (they always do: the solve carved them from the
/// same counts).
#[inline(always)]
fn eval_all<P: Stages>(
    prob: &mut P,
    s: Shape,
    xs: &[f64],
    u: &[f64],
    c: &mut [f64],
    jac: &mut [f64],
) -> bool {
    let (nx, nu, nw) = (s.nx, s.nu, s.nx + s.nu);
    let (mut c, mut jac) = (c, jac);
    for k in 0..=s.n {
        let m = prob.count(k);
        let uk: &[f64] = if k < s.n {
            u.get(k * nu..(k + 1) * nu).unwrap_or(&[])
        } else {
            &[]
        };
        let (Some(xk), Some(ck), Some(jk)) = (
            xs.get(k * nx..(k + 1) * nx),
            cut(&mut c, m),
            cut(&mut jac, m * nw),
        ) else {
            return false;
        };
        prob.eval(k, xk, uk, ck, jk);
    }
    true
}

/// The largest entry of the linear cost terms, for a scale-aware tolerance.
#[inline(always)]
fn cost_scale<P: Stages>(prob: &P, s: Shape) -> f64 {
    let mut m = 0.0f64;
    for k in 0..=s.n {
        let c = prob.cost(k);
        m = m.max(amax(c.qv));
        if k < s.n {
            m = m.max(amax(c.rv));
        }
    }
    m
}

/// The objective at the iterate, constants included (infinite if a stage
/// cost does not fit the shape).
#[inline(always)]
fn objective<P: Stages>(prob: &P, s: Shape, xs: &[f64], u: &[f64]) -> f64 {
    let (nx, nu) = (s.nx, s.nu);
    let mut acc = 0.0;
    for (k, xk) in xs.chunks_exact(nx).enumerate().take(s.n + 1) {
        let Some(c) = cost_of(prob, s, k) else {
            return f64::INFINITY;
        };
        acc += c.constant + dot(c.qv, xk);
        for (xi, q) in xk.iter().zip(c.q.chunks_exact(nx)) {
            acc += 0.5 * xi * dot(q, xk);
        }
        if k < s.n {
            let uk = u.get(k * nu..(k + 1) * nu).unwrap_or(&[]);
            acc += dot(c.rv, uk);
            for (ui, r) in uk.iter().zip(c.r.chunks_exact(nu)) {
                acc += 0.5 * ui * dot(r, uk);
            }
            for (xi, m) in xk.iter().zip(c.m.chunks_exact(nu)) {
                acc += xi * dot(m, uk);
            }
        }
    }
    acc
}

/// Per-stage gradients of the Lagrangian's stage terms at the iterate,
/// into `gx0` ((N+1)·nx) and `gu0` (N·nu): the cost, `Jᵀz` and the bound
/// multipliers.
#[inline(always)]
fn stage_gradients<P: Stages>(prob: &P, s: Shape, w: &mut View<'_>, u: &[f64]) -> bool {
    let (nx, nu, n, nv) = (s.nx, s.nu, s.n, s.n * s.nu);
    let (zl, zh) = w.zb.split_at(nv.min(w.zb.len()));
    // Stage by stage, not zipped (see `direction`).
    let mut states = w.xs.chunks_exact(nx);
    for (k, gx) in w.gx0.chunks_exact_mut(nx).enumerate() {
        let Some(xk) = states.next() else {
            return false;
        };
        let Some(c) = cost_of(prob, s, k) else {
            return false;
        };
        for ((g, qv), q) in gx.iter_mut().zip(c.qv).zip(c.q.chunks_exact(nx)) {
            *g = qv + dot(q, xk);
        }
        if k < n {
            let (Some(uk), Some(gu), Some(zl), Some(zh)) = (
                u.get(k * nu..(k + 1) * nu),
                w.gu0.get_mut(k * nu..(k + 1) * nu),
                zl.get(k * nu..(k + 1) * nu),
                zh.get(k * nu..(k + 1) * nu),
            ) else {
                return false;
            };
            for (g, m) in gx.iter_mut().zip(c.m.chunks_exact(nu)) {
                *g += dot(m, uk);
            }
            // gu = r + R u + Mᵀx, then the bound duals' part.
            for ((g, rv), r) in gu.iter_mut().zip(c.rv).zip(c.r.chunks_exact(nu)) {
                *g = rv + dot(r, uk);
            }
            for (x, m) in xk.iter().zip(c.m.chunks_exact(nu)) {
                for (g, m) in gu.iter_mut().zip(m) {
                    *g += m * x;
                }
            }
            for ((g, zh), zl) in gu.iter_mut().zip(zh).zip(zl) {
                *g = *g + zh - zl;
            }
        }
    }
    add_constraint_gradients(s, w.jac, |k| prob.count(k), w.z, w.gx0, w.gu0);
    true
}

/// `g_k += Σ_i t_i ∇c_{k,i}` over every stage, the state part into `gx` and
/// the input part into `gu`, with the weights `t`.
#[inline(always)]
fn add_constraint_gradients(
    s: Shape,
    jac: &[f64],
    counts: impl Fn(usize) -> usize,
    t: &[f64],
    gx: &mut [f64],
    gu: &mut [f64],
) {
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    let p = t.len();
    let mut off = 0;
    for k in 0..=n {
        let m = counts(k);
        let (Some(gxk), mut guk) = (
            gx.get_mut(k * nx..(k + 1) * nx),
            gu.get_mut(k * nu..(k + 1) * nu),
        ) else {
            return;
        };
        for i in stage_range(off, m, p) {
            let t = t[i];
            if t == 0.0 {
                continue;
            }
            let Some((rx, ru)) = jac_row(jac, i, nx, nu) else {
                return;
            };
            for (g, r) in gxk.iter_mut().zip(rx) {
                *g += t * r;
            }
            if let Some(guk) = guk.as_deref_mut() {
                for (g, r) in guk.iter_mut().zip(ru) {
                    *g += t * r;
                }
            }
        }
        off += m;
    }
}

/// The Newton system's per-stage linear terms into `gx`, `gu`: the
/// Lagrangian gradients plus, for every constraint, `Jᵀ(z∘rp − rc)/s`,
/// and the same for the bounds. The weights `(z∘rp − rc)/s` go through
/// `jdu`, which the slack step of [`direction`] overwrites afterwards.
#[inline(always)]
fn newton_rhs(s: Shape, w: &mut View<'_>, counts: impl Fn(usize) -> usize) {
    let nv = s.n * s.nu;
    w.gx.copy_from_slice(w.gx0);
    {
        // The weight of bound entry b is `(z/s)_b rp_b − rc_b/s_b`.
        let nvc = nv.min(w.zb.len());
        let (zl, zh) = w.zsb.split_at(nvc);
        let (rl, rh) = w.rpb.split_at(nvc);
        let (cl, ch) = w.rcb.split_at(nvc);
        let (sl, sh) = w.isb.split_at(nvc);
        for (idx, (gu, gu0)) in w.gu.iter_mut().zip(w.gu0.iter()).enumerate() {
            // Lower bound: ∇c = −e; upper bound: ∇c = +e.
            let (Some(zl), Some(rl), Some(cl), Some(sl)) =
                (zl.get(idx), rl.get(idx), cl.get(idx), sl.get(idx))
            else {
                return;
            };
            let (Some(zh), Some(rh), Some(ch), Some(sh)) =
                (zh.get(idx), rh.get(idx), ch.get(idx), sh.get(idx))
            else {
                return;
            };
            let tl = zl * rl - cl * sl;
            let th = zh * rh - ch * sh;
            *gu = gu0 + th - tl;
        }
    }
    for ((t, (zs, rp)), (rc, is)) in w
        .jdu
        .iter_mut()
        .zip(w.zs.iter().zip(w.rp.iter()))
        .zip(w.rc.iter().zip(w.is.iter()))
    {
        *t = zs * rp - rc * is;
    }
    add_constraint_gradients(s, w.jac, counts, w.jdu, w.gx, w.gu);
}

/// `out_k = gu_k + Bᵀλ_{k+1}` with `λ_N = gx_N`, `λ_k = gx_k + Aᵀλ_{k+1}`:
/// the gradient in the inputs of a sum of stage terms with these
/// per-stage gradients, through the dynamics.
#[inline(always)]
fn adjoint(
    dy: &Dynamics<'_>,
    s: Shape,
    gx: &[f64],
    gu: &[f64],
    out: &mut [f64],
    lam: &mut [f64],
    tmp: &mut [f64],
) {
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    let Some(last) = gx.get(n * nx..(n + 1) * nx) else {
        return;
    };
    lam.copy_from_slice(last);
    for k in (0..n).rev() {
        let (Some(guk), Some(ok)) = (
            gu.get(k * nu..(k + 1) * nu),
            out.get_mut(k * nu..(k + 1) * nu),
        ) else {
            return;
        };
        for (j, (o, g)) in ok.iter_mut().zip(guk).enumerate() {
            let mut v = *g;
            for i in 0..nx {
                v += dy.b[i * nu + j] * lam[i];
            }
            *o = v;
        }
        if k > 0 {
            let Some(gxk) = gx.get(k * nx..(k + 1) * nx) else {
                return;
            };
            for (j, (t, g)) in tmp.iter_mut().zip(gxk).enumerate() {
                let mut v = *g;
                if j < s.na {
                    for i in 0..s.na {
                        v += dy.a[i * nx + j] * lam[i];
                    }
                }
                *t = v;
            }
            lam.copy_from_slice(tmp);
        }
    }
}

/// The backward Riccati recursion of the Newton system's matrices: for
/// every stage the factor of `R̃uu_k` and the gain `K_k = −R̃uu⁻¹R̃ux`.
#[inline(always)]
fn factor<P: Stages>(
    dy: &Dynamics<'_>,
    prob: &mut P,
    s: Shape,
    w: &mut View<'_>,
    p: usize,
) -> bool {
    let (nx, nu, n, na) = (s.nx, s.nu, s.n, s.na);
    let mut off = p.saturating_sub(prob.count(n));
    // P_N = Q̃_N.
    if !stage_hessian(prob, s, w, n, off) {
        return false;
    }
    w.pm.copy_from_slice(w.qt);
    for k in (0..n).rev() {
        off = off.saturating_sub(prob.count(k));
        if !stage_hessian(prob, s, w, k, off) {
            return false;
        }
        // PA = P A (zero beyond column na), PB = P B.
        for i in 0..nx {
            for j in 0..nx {
                let mut v = 0.0;
                if j < na {
                    for l in 0..na {
                        v += w.pm[i * nx + l] * dy.a[l * nx + j];
                    }
                }
                w.pa[i * nx + j] = v;
            }
            for j in 0..nu {
                let mut v = 0.0;
                for l in 0..nx {
                    v += w.pm[i * nx + l] * dy.b[l * nu + j];
                }
                w.pb[i * nu + j] = v;
            }
        }
        let (Some(ruu), Some(gain)) = (
            w.ruu.get_mut(k * nu * nu..(k + 1) * nu * nu),
            w.gain.get_mut(k * nu * nx..(k + 1) * nu * nx),
        ) else {
            return false;
        };
        // R̃uu = R̃ + BᵀPB, R̃ux = M̃ᵀ + BᵀPA.
        for a in 0..nu {
            for b in 0..nu {
                let mut v = w.rt[a * nu + b];
                for l in 0..nx {
                    v += dy.b[l * nu + a] * w.pb[l * nu + b];
                }
                ruu[a * nu + b] = v;
            }
            for j in 0..nx {
                let mut v = w.mt[j * nu + a];
                if j < na {
                    for l in 0..nx {
                        v += dy.b[l * nu + a] * w.pa[l * nx + j];
                    }
                }
                w.rux[a * nx + j] = v;
            }
        }
        if !factor_spd(ruu, w.diag, nu) {
            return false;
        }
        // K = −R̃uu⁻¹ R̃ux, column by column.
        let Some(col) = w.v1.get_mut(..nu) else {
            return false;
        };
        for j in 0..nx {
            for a in 0..nu {
                col[a] = w.rux[a * nx + j];
            }
            cholesky_solve(ruu, nu, col);
            for a in 0..nu {
                gain[a * nx + j] = -col[a];
            }
        }
        if k == 0 {
            break;
        }
        // P ← Q̃ + AᵀPA + R̃uxᵀK, symmetrized against rounding.
        for i in 0..nx {
            for j in 0..nx {
                let mut v = w.qt[i * nx + j];
                if i < na && j < na {
                    for l in 0..na {
                        v += dy.a[l * nx + i] * w.pa[l * nx + j];
                    }
                }
                for a in 0..nu {
                    v += w.rux[a * nx + i] * gain[a * nx + j];
                }
                w.pn[i * nx + j] = v;
            }
        }
        for i in 0..nx {
            for j in 0..nx {
                w.pm[i * nx + j] = 0.5 * (w.pn[i * nx + j] + w.pn[j * nx + i]);
            }
        }
    }
    true
}

/// The Newton system's stage Hessian blocks into `qt`, `mt`, `rt`: the
/// cost, the constraints' curvature weighted by `z`, and `Jᵀ(Z/S)J`.
#[inline(always)]
fn stage_hessian<P: Stages>(
    prob: &mut P,
    s: Shape,
    w: &mut View<'_>,
    k: usize,
    off: usize,
) -> bool {
    let (nx, nu, n, nv) = (s.nx, s.nu, s.n, s.n * s.nu);
    let p = w.z.len();
    let Some(c) = cost_of(prob, s, k) else {
        return false;
    };
    w.qt.copy_from_slice(c.q);
    let m = prob.count(k);
    let range = stage_range(off, m, p);
    if k > 0 {
        let (Some(xk), Some(zk)) = (w.xs.get(k * nx..(k + 1) * nx), w.z.get(range.clone())) else {
            return false;
        };
        prob.add_hessian(k, xk, zk, w.qt);
    }
    if k < n {
        let Some(c) = cost_of(prob, s, k) else {
            return false;
        };
        w.mt.copy_from_slice(c.m);
        w.rt.copy_from_slice(c.r);
        for j in 0..nu {
            let idx = k * nu + j;
            let (Some(zl), Some(zh)) = (w.zsb.get(idx), w.zsb.get(nv + idx)) else {
                return false;
            };
            w.rt[j * nu + j] += zl + zh;
        }
    }
    for i in range {
        let d = w.zs[i];
        let Some((rx, ru)) = jac_row(w.jac, i, nx, nu) else {
            return false;
        };
        for a in 0..nx {
            let ra = d * rx[a];
            if ra == 0.0 {
                continue;
            }
            for b in 0..nx {
                w.qt[a * nx + b] += ra * rx[b];
            }
            if k < n {
                for b in 0..nu {
                    w.mt[a * nu + b] += ra * ru[b];
                }
            }
        }
        if k < n {
            for a in 0..nu {
                let ra = d * ru[a];
                if ra == 0.0 {
                    continue;
                }
                for b in 0..nu {
                    w.rt[a * nu + b] += ra * ru[b];
                }
            }
        }
    }
    true
}

/// The Newton direction for the current `rc`, `rcb`, with the Riccati
/// factors in place: the backward pass of the affine terms, the forward
/// rollout of `Δu_k = K_kΔx_k + k_k`, then the slacks' and duals' steps.
#[inline(always)]
fn direction<P: Stages>(dy: &Dynamics<'_>, prob: &P, s: Shape, w: &mut View<'_>, p: usize) -> bool {
    let (nx, nu, n, nv) = (s.nx, s.nu, s.n, s.n * s.nu);
    newton_rhs(s, w, |k| prob.count(k));
    // Backward: p_N = g_N; ρ_k = g_u,k + Bᵀp_{k+1}; k_k = −R̃uu⁻¹ρ_k;
    // p_k = g_x,k + Aᵀp_{k+1} + K_kᵀρ_k. `v1` holds p.
    let Some(last) = w.gx.get(n * nx..(n + 1) * nx) else {
        return false;
    };
    w.v1.copy_from_slice(last);
    for k in (0..n).rev() {
        let (Some(rho), Some(guk), Some(gain), Some(ruu)) = (
            w.kk.get_mut(k * nu..(k + 1) * nu),
            w.gu.get(k * nu..(k + 1) * nu),
            w.gain.get(k * nu * nx..(k + 1) * nu * nx),
            w.ruu.get(k * nu * nu..(k + 1) * nu * nu),
        ) else {
            return false;
        };
        for (j, (r, g)) in rho.iter_mut().zip(guk).enumerate() {
            let mut v = *g;
            for i in 0..nx {
                v += dy.b[i * nu + j] * w.v1[i];
            }
            *r = v;
        }
        if k > 0 {
            let Some(gxk) = w.gx.get(k * nx..(k + 1) * nx) else {
                return false;
            };
            for (j, (t, g)) in w.v2.iter_mut().zip(gxk).enumerate() {
                let mut v = *g;
                if j < s.na {
                    for i in 0..s.na {
                        v += dy.a[i * nx + j] * w.v1[i];
                    }
                }
                for a in 0..nu {
                    v += gain[a * nx + j] * rho[a];
                }
                *t = v;
            }
            w.v1.copy_from_slice(w.v2);
        }
        cholesky_solve(ruu, nu, rho);
        for v in rho.iter_mut() {
            *v = -*v;
        }
    }
    // Forward: Δx_0 = 0.
    {
        let mut states = w.dxs.chunks_exact_mut(nx);
        let Some(mut dx) = states.next() else {
            return false;
        };
        dx.fill(0.0);
        // The per-stage blocks are taken one by one rather than zipped:
        // a zip of chunk iterators computes its length by a division the
        // optimizer keeps (with a divide-by-zero panic) when it does not
        // inline the zip.
        let (mut gains, mut kks) = (w.gain.chunks_exact(nu * nx), w.kk.chunks_exact(nu));
        let mut dus = w.du.chunks_exact_mut(nu);
        for next in states.take(n) {
            let (Some(gain), Some(kk), Some(du)) = (gains.next(), kks.next(), dus.next()) else {
                return false;
            };
            for ((d, kk), g) in du.iter_mut().zip(kk).zip(gain.chunks_exact(nx)) {
                *d = kk + dot(g, dx);
            }
            for (i, ((x, a), b)) in next
                .iter_mut()
                .zip(dy.a.chunks_exact(nx))
                .zip(dy.b.chunks_exact(nu))
                .enumerate()
            {
                let ax = if i < s.na { dot_n(a, dx, s.na) } else { 0.0 };
                *x = ax + dot(b, du);
            }
            dx = next;
        }
    }
    // Slacks and duals.
    let mut off = 0;
    for k in 0..=n {
        let m = prob.count(k);
        let (Some(dx), du) = (
            w.dxs.get(k * nx..(k + 1) * nx),
            w.du.get(k * nu..(k + 1) * nu),
        ) else {
            return false;
        };
        for i in stage_range(off, m, p) {
            let Some((rx, ru)) = jac_row(w.jac, i, nx, nu) else {
                return false;
            };
            let mut jd = dot(rx, dx);
            if let Some(du) = du {
                jd += dot(ru, du);
            }
            w.jdu[i] = jd;
            w.dz[i] = w.zs[i] * (jd + w.rp[i]) - w.rc[i] * w.is[i];
            w.ds[i] = -(w.rc[i] + w.sl[i] * w.dz[i]) * w.iz[i];
        }
        off += m;
    }
    let nvc = nv.min(w.dzb.len());
    for (k, du) in w.du.iter().enumerate().take(nvc) {
        for (idx, jd) in [(k, -du), (nv + k, *du)] {
            let (Some(&zs), Some(&is), Some(&iz), Some(&sb), Some(&rpb), Some(&rcb)) = (
                w.zsb.get(idx),
                w.isb.get(idx),
                w.izb.get(idx),
                w.sb.get(idx),
                w.rpb.get(idx),
                w.rcb.get(idx),
            ) else {
                return false;
            };
            let dzb = zs * (jd + rpb) - rcb * is;
            let (Some(d), Some(ds)) = (w.dzb.get_mut(idx), w.dsb.get_mut(idx)) else {
                return false;
            };
            *d = dzb;
            *ds = -(rcb + sb * dzb) * iz;
        }
    }
    true
}

/// Cholesky with a growing diagonal shift on failure (the matrix is
/// positive definite in exact arithmetic but can lose it to rounding).
/// [`cholesky`] writes only the lower triangle, so the strict upper
/// triangle and the saved diagonal restore the matrix for a retry.
#[inline(always)]
fn factor_spd(m: &mut [f64], diag: &mut [f64], n: usize) -> bool {
    let mut scale = 0.0f64;
    for k in 0..n {
        diag[k] = m[k * n + k];
        scale = scale.max(diag[k].abs());
    }
    let mut shift = scale * 1e-12;
    for attempt in 0..4 {
        if attempt > 0 {
            shift *= 100.0;
            for i in 0..n {
                for j in 0..i {
                    m[i * n + j] = m[j * n + i];
                }
                m[i * n + i] = diag[i] + shift;
            }
        }
        if cholesky(m, n) {
            return true;
        }
    }
    false
}

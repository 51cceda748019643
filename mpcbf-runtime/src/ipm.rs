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
    /// Relative tolerance on residuals and complementarity. Default 1e-9.
    pub tol: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            max_iter: 40,
            tol: 1e-9,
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
}

/// Floats of scratch memory for a problem of this shape.
pub const fn work_len(s: Shape) -> usize {
    let (nx, nu, n, p) = (s.nx, s.nu, s.n, s.p);
    let nw = nx + nu;
    let nv = n * nu;
    p * nw + 10 * p // constraints: jac, c, s, z, rp, rc, ds, dz, dsa, dza, jdu
        + p
        + 14 * nv // bounds (7 × 2nv)
        + 5 * nv // du, rd, gu, gu0, kk
        + 4 * (n + 1) * nx // xs, dxs, gx, gx0
        + n * (nu * nx + nu * nu) // K_k and the factor of R̃uu_k
        + 4 * nx * nx + 3 * nx * nu + 2 * nu * nu + 2 * nx // Riccati scratch
}

/// The solver's scratch memory, carved from one caller-provided slice.
pub struct Work<'a> {
    s: Shape,
    c: &'a mut [f64],
    jac: &'a mut [f64],
    sl: &'a mut [f64],
    z: &'a mut [f64],
    rp: &'a mut [f64],
    rc: &'a mut [f64],
    ds: &'a mut [f64],
    dz: &'a mut [f64],
    dsa: &'a mut [f64],
    dza: &'a mut [f64],
    jdu: &'a mut [f64],
    // Bounds: index k is the lower bound of input entry k, nv + k the upper.
    sb: &'a mut [f64],
    zb: &'a mut [f64],
    rpb: &'a mut [f64],
    rcb: &'a mut [f64],
    dsb: &'a mut [f64],
    dzb: &'a mut [f64],
    dsba: &'a mut [f64],
    du: &'a mut [f64],
    rd: &'a mut [f64],
    gu: &'a mut [f64],
    kk: &'a mut [f64],
    xs: &'a mut [f64],
    dxs: &'a mut [f64],
    gx: &'a mut [f64],
    gx0: &'a mut [f64],
    gu0: &'a mut [f64],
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

/// Splits `len` floats off the front of `buf`.
pub fn take<'a>(buf: &mut &'a mut [f64], len: usize) -> &'a mut [f64] {
    let b = core::mem::take(buf);
    let (head, tail) = b.split_at_mut(len);
    *buf = tail;
    head
}

impl<'a> Work<'a> {
    /// Carves the work areas out of `buf`, which must hold
    /// [`work_len`]`(shape)` floats.
    pub fn new(buf: &'a mut [f64], s: Shape) -> Option<Self> {
        if buf.len() < work_len(s) {
            return None;
        }
        let (nx, nu, n, p) = (s.nx, s.nu, s.n, s.p);
        let (nw, nv) = (nx + nu, n * nu);
        let mut b = buf;
        Some(Work {
            s,
            c: take(&mut b, p),
            jac: take(&mut b, p * nw),
            sl: take(&mut b, p),
            z: take(&mut b, p),
            rp: take(&mut b, p),
            rc: take(&mut b, p),
            ds: take(&mut b, p),
            dz: take(&mut b, p),
            dsa: take(&mut b, p),
            dza: take(&mut b, p),
            jdu: take(&mut b, p),
            sb: take(&mut b, 2 * nv),
            zb: take(&mut b, 2 * nv),
            rpb: take(&mut b, 2 * nv),
            rcb: take(&mut b, 2 * nv),
            dsb: take(&mut b, 2 * nv),
            dzb: take(&mut b, 2 * nv),
            dsba: take(&mut b, 2 * nv),
            du: take(&mut b, nv),
            rd: take(&mut b, nv),
            gu: take(&mut b, nv),
            kk: take(&mut b, nv),
            xs: take(&mut b, (n + 1) * nx),
            dxs: take(&mut b, (n + 1) * nx),
            gx: take(&mut b, (n + 1) * nx),
            gx0: take(&mut b, (n + 1) * nx),
            gu0: take(&mut b, nv),
            gain: take(&mut b, n * nu * nx),
            ruu: take(&mut b, n * nu * nu),
            pm: take(&mut b, nx * nx),
            pa: take(&mut b, nx * nx),
            qt: take(&mut b, nx * nx),
            pn: take(&mut b, nx * nx),
            pb: take(&mut b, nx * nu),
            mt: take(&mut b, nx * nu),
            rux: take(&mut b, nu * nx),
            rt: take(&mut b, nu * nu),
            diag: take(&mut b, nu * nu),
            v1: take(&mut b, nx),
            v2: take(&mut b, nx),
        })
    }

    /// The constraint values `c_{k,i}` at the last evaluation, stage by
    /// stage in the order of [`Stages::count`].
    pub fn constraint_values(&self) -> &[f64] {
        self.c
    }

    /// The states `x_0 … x_N` of the last iterate's rollout.
    pub fn states(&self) -> &[f64] {
        self.xs
    }
}

/// The largest step in `(0, 1]` keeping `v + α dv ≥ 0`.
#[inline(always)]
fn max_step(v: &[f64], dv: &[f64]) -> f64 {
    let mut a = 1.0f64;
    for i in 0..v.len() {
        if dv[i] < 0.0 {
            let t = -v[i] / dv[i];
            if t < a {
                a = t;
            }
        }
    }
    a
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

/// Solves from the starting inputs `u` (overwritten by the solution), with
/// `x0` the initial state; the solution's states are then in
/// [`Work::states`].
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
) -> Outcome {
    let s = prob.shape();
    if s.nx != w.s.nx || s.nu != w.s.nu || s.n != w.s.n || s.p > w.s.p || x0.len() < s.nx {
        return Outcome {
            converged: false,
            iterations: 0,
            objective: f64::INFINITY,
        };
    }
    let nv = s.n * s.nu;
    let failed = |iterations| Outcome {
        converged: false,
        iterations,
        objective: f64::INFINITY,
    };
    let Some(p) = total(prob, s) else {
        return failed(0);
    };
    let nb = 2 * nv;
    // Start strictly inside the bounds, and with slacks that make the
    // general constraints feasible; the duals start at one.
    for k in 0..nv {
        let width = hi[k] - lo[k];
        u[k] = u[k].clamp(lo[k] + 1e-3 * width, hi[k] - 1e-3 * width);
        if !u[k].is_finite() {
            u[k] = 0.5 * (lo[k] + hi[k]);
        }
    }
    rollout(dynamics, s, x0, u, w.xs);
    eval_all(prob, s, w.xs, u, w.c, w.jac);
    for i in 0..p {
        w.sl[i] = if w.c[i].is_finite() {
            (-w.c[i]).max(1e-2)
        } else {
            1.0
        };
        w.z[i] = 1.0;
    }
    for k in 0..nv {
        w.sb[k] = u[k] - lo[k];
        w.sb[nv + k] = hi[k] - u[k];
    }
    w.zb[..nb].fill(1.0);
    let gscale = 1.0 + cost_scale(prob, s);
    let mut it = 0;
    loop {
        rollout(dynamics, s, x0, u, w.xs);
        eval_all(prob, s, w.xs, u, w.c, w.jac);
        // Dual residual: the gradient of the Lagrangian in the inputs.
        stage_gradients(prob, s, w, u);
        adjoint(dynamics, s, w.gx0, w.gu0, w.rd, w.v1, w.v2);
        for i in 0..p {
            w.rp[i] = w.c[i] + w.sl[i];
        }
        for k in 0..nv {
            w.rpb[k] = lo[k] - u[k] + w.sb[k];
            w.rpb[nv + k] = u[k] - hi[k] + w.sb[nv + k];
        }
        let mu = (dot(&w.sl[..p], &w.z[..p]) + dot(&w.sb[..nb], &w.zb[..nb])) / (p + nb) as f64;
        // `amax` returns NaN if any entry is NaN.
        let dres = amax(&w.rd[..nv]);
        if !mu.is_finite() || !dres.is_finite() {
            return failed(it);
        }
        let pres = amax(&w.rp[..p]).max(amax(&w.rpb[..nb]));
        if dres <= settings.tol * gscale
            && pres <= settings.tol * (1.0 + amax(&w.c[..p]))
            && mu <= settings.tol
        {
            return Outcome {
                converged: true,
                iterations: it,
                objective: objective(prob, s, w.xs, u),
            };
        }
        // Duals that explode mean the constraints cannot all hold. At an
        // optimum they balance the cost's gradient, so a million times its
        // scale is far beyond any feasible problem's; stopping there spares
        // infeasible subproblems (sets that cannot be reached) most of their
        // iterations. A false stop only costs a plan: verification decides.
        let dual_cap = 1e6 * gscale;
        if it >= settings.max_iter || amax(&w.z[..p]) > dual_cap || amax(&w.zb[..nb]) > dual_cap {
            return Outcome {
                converged: false,
                iterations: it,
                objective: objective(prob, s, w.xs, u),
            };
        }
        it += 1;
        if !factor(dynamics, prob, s, w, p) {
            return failed(it);
        }

        // Predictor: rc = s∘z.
        for i in 0..p {
            w.rc[i] = w.sl[i] * w.z[i];
        }
        for k in 0..nb {
            w.rcb[k] = w.sb[k] * w.zb[k];
        }
        direction(dynamics, prob, s, w);
        let alpha = max_step(&w.sl[..p], &w.ds[..p])
            .min(max_step(&w.z[..p], &w.dz[..p]))
            .min(max_step(&w.sb[..nb], &w.dsb[..nb]))
            .min(max_step(&w.zb[..nb], &w.dzb[..nb]));
        let mut mu_aff = 0.0;
        for i in 0..p {
            mu_aff += (w.sl[i] + alpha * w.ds[i]) * (w.z[i] + alpha * w.dz[i]);
        }
        for k in 0..nb {
            mu_aff += (w.sb[k] + alpha * w.dsb[k]) * (w.zb[k] + alpha * w.dzb[k]);
        }
        mu_aff /= (p + nb) as f64;
        let ratio = (mu_aff / mu).clamp(0.0, 1.0);
        let sigma = ratio * ratio * ratio;

        // Corrector: rc = s∘z + Δs_aff∘Δz_aff − σμ.
        w.dsa[..p].copy_from_slice(&w.ds[..p]);
        w.dza[..p].copy_from_slice(&w.dz[..p]);
        w.dsba[..nb].copy_from_slice(&w.dsb[..nb]);
        for i in 0..p {
            w.rc[i] = w.sl[i] * w.z[i] + w.dsa[i] * w.dza[i] - sigma * mu;
        }
        for k in 0..nb {
            // dzb still holds the affine direction here.
            w.rcb[k] = w.sb[k] * w.zb[k] + w.dsba[k] * w.dzb[k] - sigma * mu;
        }
        direction(dynamics, prob, s, w);
        let step = (0.99
            * max_step(&w.sl[..p], &w.ds[..p])
                .min(max_step(&w.z[..p], &w.dz[..p]))
                .min(max_step(&w.sb[..nb], &w.dsb[..nb]))
                .min(max_step(&w.zb[..nb], &w.dzb[..nb])))
        .min(1.0);
        for j in 0..nv {
            u[j] += step * w.du[j];
        }
        for i in 0..p {
            w.sl[i] = (w.sl[i] + step * w.ds[i]).max(1e-300);
            w.z[i] = (w.z[i] + step * w.dz[i]).max(1e-300);
        }
        for k in 0..nb {
            w.sb[k] = (w.sb[k] + step * w.dsb[k]).max(1e-300);
            w.zb[k] = (w.zb[k] + step * w.dzb[k]).max(1e-300);
        }
    }
}

/// `x_0 = x0`, `x_{k+1} = A x_k + B u_k + c`.
#[inline(always)]
pub fn rollout(dy: &Dynamics<'_>, s: Shape, x0: &[f64], u: &[f64], xs: &mut [f64]) {
    let (nx, nu) = (s.nx, s.nu);
    xs[..nx].copy_from_slice(&x0[..nx]);
    for k in 0..s.n {
        let (head, tail) = xs.split_at_mut((k + 1) * nx);
        let xk = &head[k * nx..];
        let uk = &u[k * nu..(k + 1) * nu];
        for i in 0..nx {
            tail[i] = dy.c[i]
                + dot(&dy.a[i * nx..(i + 1) * nx], xk)
                + dot(&dy.b[i * nu..(i + 1) * nu], uk);
        }
    }
}

#[inline(always)]
fn eval_all<P: Stages>(
    prob: &mut P,
    s: Shape,
    xs: &[f64],
    u: &[f64],
    c: &mut [f64],
    jac: &mut [f64],
) {
    let (nx, nu, nw) = (s.nx, s.nu, s.nx + s.nu);
    let mut off = 0;
    for k in 0..=s.n {
        let m = prob.count(k);
        let uk: &[f64] = if k < s.n {
            &u[k * nu..(k + 1) * nu]
        } else {
            &[]
        };
        prob.eval(
            k,
            &xs[k * nx..(k + 1) * nx],
            uk,
            &mut c[off..off + m],
            &mut jac[off * nw..(off + m) * nw],
        );
        off += m;
    }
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

#[inline(always)]
fn objective<P: Stages>(prob: &P, s: Shape, xs: &[f64], u: &[f64]) -> f64 {
    let (nx, nu) = (s.nx, s.nu);
    let mut acc = 0.0;
    for k in 0..=s.n {
        let c = prob.cost(k);
        let xk = &xs[k * nx..(k + 1) * nx];
        acc += c.constant + dot(c.qv, xk);
        for i in 0..nx {
            acc += 0.5 * xk[i] * dot(&c.q[i * nx..(i + 1) * nx], xk);
        }
        if k < s.n {
            let uk = &u[k * nu..(k + 1) * nu];
            acc += dot(c.rv, uk);
            for i in 0..nu {
                acc += 0.5 * uk[i] * dot(&c.r[i * nu..(i + 1) * nu], uk);
            }
            for i in 0..nx {
                acc += xk[i] * dot(&c.m[i * nu..(i + 1) * nu], uk);
            }
        }
    }
    acc
}

/// Per-stage gradients of the Lagrangian's stage terms at the iterate,
/// into `gx0` ((N+1)·nx) and `gu0` (N·nu): the cost, `Jᵀz` and the bound
/// multipliers.
#[inline(always)]
fn stage_gradients<P: Stages>(prob: &P, s: Shape, w: &mut Work<'_>, u: &[f64]) {
    let (nx, nu, n, nv) = (s.nx, s.nu, s.n, s.n * s.nu);
    for k in 0..=n {
        let c = prob.cost(k);
        let xk = &w.xs[k * nx..(k + 1) * nx];
        let gx = &mut w.gx0[k * nx..(k + 1) * nx];
        for i in 0..nx {
            gx[i] = c.qv[i] + dot(&c.q[i * nx..(i + 1) * nx], xk);
        }
        if k < n {
            let uk = &u[k * nu..(k + 1) * nu];
            for i in 0..nx {
                gx[i] += dot(&c.m[i * nu..(i + 1) * nu], uk);
            }
            let gu = &mut w.gu0[k * nu..(k + 1) * nu];
            for j in 0..nu {
                let mut v = c.rv[j] + dot(&c.r[j * nu..(j + 1) * nu], uk);
                for i in 0..nx {
                    v += c.m[i * nu + j] * xk[i];
                }
                let idx = k * nu + j;
                gu[j] = v + w.zb[nv + idx] - w.zb[idx];
            }
        }
    }
    add_constraint_gradients(s, w.jac, |k| prob.count(k), |i| w.z[i], w.gx0, w.gu0);
}

/// `g_k += Σ_i t_i ∇c_{k,i}` over every stage, the state part into `gx` and
/// the input part into `gu`, with `t_i = weight(i)`.
#[inline(always)]
fn add_constraint_gradients(
    s: Shape,
    jac: &[f64],
    counts: impl Fn(usize) -> usize,
    weight: impl Fn(usize) -> f64,
    gx: &mut [f64],
    gu: &mut [f64],
) {
    let (nx, nu, n, nw) = (s.nx, s.nu, s.n, s.nx + s.nu);
    let mut off = 0;
    for k in 0..=n {
        let m = counts(k);
        for i in off..off + m {
            let t = weight(i);
            if t == 0.0 {
                continue;
            }
            let row = &jac[i * nw..(i + 1) * nw];
            for l in 0..nx {
                gx[k * nx + l] += t * row[l];
            }
            if k < n {
                for j in 0..nu {
                    gu[k * nu + j] += t * row[nx + j];
                }
            }
        }
        off += m;
    }
}

/// The Newton system's per-stage linear terms into `gx`, `gu`: the
/// Lagrangian gradients plus, for every constraint, `Jᵀ(z∘rp − rc)/s`,
/// and the same for the bounds.
#[inline(always)]
fn newton_rhs(s: Shape, w: &mut Work<'_>, counts: impl Fn(usize) -> usize) {
    let (nx, n, nv) = (s.nx, s.n, s.n * s.nu);
    w.gx[..(n + 1) * nx].copy_from_slice(&w.gx0[..(n + 1) * nx]);
    for idx in 0..nv {
        // Lower bound: ∇c = −e; upper bound: ∇c = +e.
        let tl = (w.zb[idx] * w.rpb[idx] - w.rcb[idx]) / w.sb[idx];
        let th = (w.zb[nv + idx] * w.rpb[nv + idx] - w.rcb[nv + idx]) / w.sb[nv + idx];
        w.gu[idx] = w.gu0[idx] + th - tl;
    }
    let t = |i: usize| (w.z[i] * w.rp[i] - w.rc[i]) / w.sl[i];
    add_constraint_gradients(s, w.jac, counts, t, w.gx, w.gu);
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
    lam.copy_from_slice(&gx[n * nx..(n + 1) * nx]);
    for k in (0..n).rev() {
        for j in 0..nu {
            let mut v = gu[k * nu + j];
            for i in 0..nx {
                v += dy.b[i * nu + j] * lam[i];
            }
            out[k * nu + j] = v;
        }
        if k > 0 {
            for j in 0..nx {
                let mut v = gx[k * nx + j];
                for i in 0..nx {
                    v += dy.a[i * nx + j] * lam[i];
                }
                tmp[j] = v;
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
    w: &mut Work<'_>,
    p: usize,
) -> bool {
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    let mut off = p - prob.count(n);
    // P_N = Q̃_N.
    stage_hessian(prob, s, w, n, off);
    w.pm.copy_from_slice(w.qt);
    for k in (0..n).rev() {
        off -= prob.count(k);
        stage_hessian(prob, s, w, k, off);
        // PA = P A, PB = P B.
        for i in 0..nx {
            for j in 0..nx {
                let mut v = 0.0;
                for l in 0..nx {
                    v += w.pm[i * nx + l] * dy.a[l * nx + j];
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
        // R̃uu = R̃ + BᵀPB, R̃ux = M̃ᵀ + BᵀPA.
        let ruu = &mut w.ruu[k * nu * nu..(k + 1) * nu * nu];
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
                for l in 0..nx {
                    v += dy.b[l * nu + a] * w.pa[l * nx + j];
                }
                w.rux[a * nx + j] = v;
            }
        }
        if !factor_spd(ruu, w.diag, nu) {
            return false;
        }
        // K = −R̃uu⁻¹ R̃ux, column by column.
        let gain = &mut w.gain[k * nu * nx..(k + 1) * nu * nx];
        for j in 0..nx {
            for a in 0..nu {
                w.v1[a] = w.rux[a * nx + j];
            }
            cholesky_solve(ruu, nu, &mut w.v1[..nu]);
            for a in 0..nu {
                gain[a * nx + j] = -w.v1[a];
            }
        }
        if k == 0 {
            break;
        }
        // P ← Q̃ + AᵀPA + R̃uxᵀK, symmetrized against rounding.
        for i in 0..nx {
            for j in 0..nx {
                let mut v = w.qt[i * nx + j];
                for l in 0..nx {
                    v += dy.a[l * nx + i] * w.pa[l * nx + j];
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
fn stage_hessian<P: Stages>(prob: &mut P, s: Shape, w: &mut Work<'_>, k: usize, off: usize) {
    let (nx, nu, n, nw, nv) = (s.nx, s.nu, s.n, s.nx + s.nu, s.n * s.nu);
    w.qt.copy_from_slice(&prob.cost(k).q[..nx * nx]);
    let m = prob.count(k);
    if k > 0 {
        prob.add_hessian(k, &w.xs[k * nx..(k + 1) * nx], &w.z[off..off + m], w.qt);
    }
    if k < n {
        let c = prob.cost(k);
        w.mt.copy_from_slice(&c.m[..nx * nu]);
        w.rt.copy_from_slice(&c.r[..nu * nu]);
        for j in 0..nu {
            let idx = k * nu + j;
            w.rt[j * nu + j] += w.zb[idx] / w.sb[idx] + w.zb[nv + idx] / w.sb[nv + idx];
        }
    }
    for i in off..off + m {
        let d = w.z[i] / w.sl[i];
        let row = &w.jac[i * nw..(i + 1) * nw];
        for a in 0..nx {
            let ra = d * row[a];
            if ra == 0.0 {
                continue;
            }
            for b in 0..nx {
                w.qt[a * nx + b] += ra * row[b];
            }
            if k < n {
                for b in 0..nu {
                    w.mt[a * nu + b] += ra * row[nx + b];
                }
            }
        }
        if k < n {
            for a in 0..nu {
                let ra = d * row[nx + a];
                if ra == 0.0 {
                    continue;
                }
                for b in 0..nu {
                    w.rt[a * nu + b] += ra * row[nx + b];
                }
            }
        }
    }
}

/// The Newton direction for the current `rc`, `rcb`, with the Riccati
/// factors in place: the backward pass of the affine terms, the forward
/// rollout of `Δu_k = K_kΔx_k + k_k`, then the slacks' and duals' steps.
#[inline(always)]
fn direction<P: Stages>(dy: &Dynamics<'_>, prob: &P, s: Shape, w: &mut Work<'_>) {
    let (nx, nu, n, nw, nv) = (s.nx, s.nu, s.n, s.nx + s.nu, s.n * s.nu);
    newton_rhs(s, w, |k| prob.count(k));
    // Backward: p_N = g_N; ρ_k = g_u,k + Bᵀp_{k+1}; k_k = −R̃uu⁻¹ρ_k;
    // p_k = g_x,k + Aᵀp_{k+1} + K_kᵀρ_k. `v1` holds p.
    w.v1.copy_from_slice(&w.gx[n * nx..(n + 1) * nx]);
    for k in (0..n).rev() {
        let rho = &mut w.kk[k * nu..(k + 1) * nu];
        for j in 0..nu {
            let mut v = w.gu[k * nu + j];
            for i in 0..nx {
                v += dy.b[i * nu + j] * w.v1[i];
            }
            rho[j] = v;
        }
        if k > 0 {
            let gain = &w.gain[k * nu * nx..(k + 1) * nu * nx];
            for j in 0..nx {
                let mut v = w.gx[k * nx + j];
                for i in 0..nx {
                    v += dy.a[i * nx + j] * w.v1[i];
                }
                for a in 0..nu {
                    v += gain[a * nx + j] * rho[a];
                }
                w.v2[j] = v;
            }
            w.v1.copy_from_slice(w.v2);
        }
        let ruu = &w.ruu[k * nu * nu..(k + 1) * nu * nu];
        cholesky_solve(ruu, nu, rho);
        for v in rho.iter_mut() {
            *v = -*v;
        }
    }
    // Forward: Δx_0 = 0.
    w.dxs[..nx].fill(0.0);
    for k in 0..n {
        let gain = &w.gain[k * nu * nx..(k + 1) * nu * nx];
        let (head, tail) = w.dxs.split_at_mut((k + 1) * nx);
        let dx = &head[k * nx..];
        for a in 0..nu {
            w.du[k * nu + a] = w.kk[k * nu + a] + dot(&gain[a * nx..(a + 1) * nx], dx);
        }
        let du = &w.du[k * nu..(k + 1) * nu];
        for i in 0..nx {
            tail[i] = dot(&dy.a[i * nx..(i + 1) * nx], dx) + dot(&dy.b[i * nu..(i + 1) * nu], du);
        }
    }
    // Slacks and duals.
    let mut off = 0;
    for k in 0..=n {
        let m = prob.count(k);
        let dx = &w.dxs[k * nx..(k + 1) * nx];
        for i in off..off + m {
            let row = &w.jac[i * nw..(i + 1) * nw];
            let mut jd = dot(&row[..nx], dx);
            if k < n {
                jd += dot(&row[nx..], &w.du[k * nu..(k + 1) * nu]);
            }
            w.jdu[i] = jd;
            w.dz[i] = (w.z[i] / w.sl[i]) * (jd + w.rp[i]) - w.rc[i] / w.sl[i];
            w.ds[i] = -(w.rc[i] + w.sl[i] * w.dz[i]) / w.z[i];
        }
        off += m;
    }
    for k in 0..nv {
        for (idx, jd) in [(k, -w.du[k]), (nv + k, w.du[k])] {
            w.dzb[idx] = (w.zb[idx] / w.sb[idx]) * (jd + w.rpb[idx]) - w.rcb[idx] / w.sb[idx];
            w.dsb[idx] = -(w.rcb[idx] + w.sb[idx] * w.dzb[idx]) / w.zb[idx];
        }
    }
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

//! A primal-dual interior-point method for the condensed convex problem
//!
//! `minimize ½ uᵀHu + fᵀu  s.t.  lo ≤ u ≤ hi,  c_i(u) ≤ 0`
//!
//! with smooth convex `c_i` supplied by [`Constraints`]. Mehrotra
//! predictor-corrector; one dense Cholesky factorization of the reduced
//! Newton matrix `H + Σ z_i ∇²c_i + Jᵀ(Z/S)J + bound terms` per iteration;
//! infeasible start; at most `max_iter` iterations, so its worst-case work
//! is bounded by `max_iter · O(p·n² + n³)`.
//!
//! Convergence is only a hint: the controller verifies every plan on the
//! exact model, so nothing here needs to be trusted.

use crate::dense::{amax, cholesky, cholesky_solve, dot};

/// The general constraints `c_i(u) ≤ 0` of one problem.
pub trait Constraints {
    /// How many.
    fn count(&self) -> usize;
    /// Writes `c_i(u)` into `c` and `∇c_i(u)` into row `i` of `jac`
    /// (count × n, row-major).
    fn eval(&mut self, u: &[f64], c: &mut [f64], jac: &mut [f64]);
    /// Adds `Σ w_i ∇²c_i(u)` to the n×n matrix `m`.
    fn add_hessian(&mut self, u: &[f64], w: &[f64], m: &mut [f64]);
    /// Row `i` of the Jacobian is zero beyond this many leading entries
    /// (causality in the condensed problem); the default is all `n`.
    fn row_len(&self, i: usize, n: usize) -> usize {
        let _ = i;
        n
    }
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
    /// `½ uᵀHu + fᵀu` at the final iterate.
    pub objective: f64,
}

/// Floats per problem of `n` variables and `p` general constraints.
pub const fn work_len(n: usize, p: usize) -> usize {
    p * n + 11 * p + 17 * n + n * n
}

/// The solver's scratch memory, carved from one caller-provided slice.
pub struct Work<'a> {
    c: &'a mut [f64],
    jac: &'a mut [f64],
    s: &'a mut [f64],
    z: &'a mut [f64],
    rp: &'a mut [f64],
    rc: &'a mut [f64],
    ds: &'a mut [f64],
    dz: &'a mut [f64],
    dsa: &'a mut [f64],
    dza: &'a mut [f64],
    jdu: &'a mut [f64],
    // Bounds: index k is the lower bound of u_k, n + k the upper one.
    sb: &'a mut [f64],
    zb: &'a mut [f64],
    rpb: &'a mut [f64],
    rcb: &'a mut [f64],
    dsb: &'a mut [f64],
    dzb: &'a mut [f64],
    dsba: &'a mut [f64],
    m: &'a mut [f64],
    diag: &'a mut [f64],
    rd: &'a mut [f64],
    du: &'a mut [f64],
}

/// Splits `len` floats off the front of `buf`.
pub fn take<'a>(buf: &mut &'a mut [f64], len: usize) -> &'a mut [f64] {
    let b = core::mem::take(buf);
    let (head, tail) = b.split_at_mut(len);
    *buf = tail;
    head
}

impl<'a> Work<'a> {
    /// Carves the work areas for `n` variables and `p` constraints out of
    /// `buf`, which must hold [`work_len`]`(n, p)` floats.
    pub fn new(buf: &'a mut [f64], n: usize, p: usize) -> Option<Self> {
        if buf.len() < work_len(n, p) {
            return None;
        }
        let mut b = buf;
        Some(Work {
            c: take(&mut b, p),
            jac: take(&mut b, p * n),
            s: take(&mut b, p),
            z: take(&mut b, p),
            rp: take(&mut b, p),
            rc: take(&mut b, p),
            ds: take(&mut b, p),
            dz: take(&mut b, p),
            dsa: take(&mut b, p),
            dza: take(&mut b, p),
            jdu: take(&mut b, p),
            sb: take(&mut b, 2 * n),
            zb: take(&mut b, 2 * n),
            rpb: take(&mut b, 2 * n),
            rcb: take(&mut b, 2 * n),
            dsb: take(&mut b, 2 * n),
            dzb: take(&mut b, 2 * n),
            dsba: take(&mut b, 2 * n),
            m: take(&mut b, n * n),
            diag: take(&mut b, n),
            rd: take(&mut b, n),
            du: take(&mut b, n),
        })
    }
}

impl Work<'_> {
    /// `c_i(u)` at the last evaluation.
    pub fn constraint_values(&self) -> &[f64] {
        self.c
    }
}

/// The largest step in `(0, 1]` keeping `v + α dv ≥ 0`.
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

/// Solves from the starting point `u` (overwritten by the solution).
#[allow(clippy::too_many_arguments)]
pub fn solve<C: Constraints>(
    h: &[f64],
    f: &[f64],
    lo: &[f64],
    hi: &[f64],
    cons: &mut C,
    w: &mut Work<'_>,
    u: &mut [f64],
    settings: &Settings,
) -> Outcome {
    let n = f.len();
    let p = cons.count();
    let nb = 2 * n;
    // Start strictly inside the bounds, and with slacks that make the
    // general constraints feasible; the duals start at one.
    for k in 0..n {
        let width = hi[k] - lo[k];
        let margin = 1e-3 * width;
        u[k] = u[k].clamp(lo[k] + margin, hi[k] - margin);
        if !u[k].is_finite() {
            u[k] = 0.5 * (lo[k] + hi[k]);
        }
    }
    cons.eval(u, w.c, w.jac);
    for i in 0..p {
        w.s[i] = if w.c[i].is_finite() {
            (-w.c[i]).max(1e-2)
        } else {
            1.0
        };
        w.z[i] = 1.0;
    }
    for k in 0..n {
        w.sb[k] = u[k] - lo[k];
        w.sb[n + k] = hi[k] - u[k];
    }
    w.zb.fill(1.0);
    let fscale = 1.0 + amax(f);
    let mut it = 0;
    loop {
        cons.eval(u, w.c, w.jac);
        // Dual residual rd = H u + f + Jᵀz + (bound gradients)ᵀ z_b.
        for i in 0..n {
            let mut v = f[i] + dot(&h[i * n..(i + 1) * n], u);
            v += w.zb[n + i] - w.zb[i];
            w.rd[i] = v;
        }
        for i in 0..p {
            let zi = w.z[i];
            let len = cons.row_len(i, n);
            for (r, j) in w.rd[..len].iter_mut().zip(&w.jac[i * n..i * n + len]) {
                *r += j * zi;
            }
        }
        for i in 0..p {
            w.rp[i] = w.c[i] + w.s[i];
        }
        for k in 0..n {
            w.rpb[k] = lo[k] - u[k] + w.sb[k];
            w.rpb[n + k] = u[k] - hi[k] + w.sb[n + k];
        }
        let mu = (dot(w.s, w.z) + dot(w.sb, w.zb)) / (p + nb) as f64;
        let objective = 0.5 * quad(h, u, n) + dot(f, u);
        if !mu.is_finite() || !objective.is_finite() {
            return Outcome {
                converged: false,
                iterations: it,
                objective,
            };
        }
        let pres = amax(w.rp).max(amax(w.rpb));
        if amax(w.rd) <= settings.tol * fscale
            && pres <= settings.tol * (1.0 + amax(w.c))
            && mu <= settings.tol
        {
            return Outcome {
                converged: true,
                iterations: it,
                objective,
            };
        }
        // Duals that explode mean the constraints cannot all hold.
        if it >= settings.max_iter || amax(w.z) > 1e12 || amax(w.zb) > 1e12 {
            return Outcome {
                converged: false,
                iterations: it,
                objective,
            };
        }
        it += 1;

        // Reduced Newton matrix.
        w.m.copy_from_slice(&h[..n * n]);
        cons.add_hessian(u, w.z, w.m);
        for i in 0..p {
            let d = w.z[i] / w.s[i];
            let len = cons.row_len(i, n);
            let row = &w.jac[i * n..i * n + len];
            for a in 0..len {
                let ra = row[a] * d;
                if ra != 0.0 {
                    let mrow = &mut w.m[a * n..a * n + len];
                    for (mb, rb) in mrow.iter_mut().zip(row) {
                        *mb += ra * rb;
                    }
                }
            }
        }
        for k in 0..n {
            w.m[k * n + k] += w.zb[k] / w.sb[k] + w.zb[n + k] / w.sb[n + k];
        }
        if !factor(w.m, w.diag, n) {
            return Outcome {
                converged: false,
                iterations: it,
                objective,
            };
        }

        // Predictor: rc = s∘z.
        for i in 0..p {
            w.rc[i] = w.s[i] * w.z[i];
        }
        for k in 0..nb {
            w.rcb[k] = w.sb[k] * w.zb[k];
        }
        direction(w, cons, n, p);
        let alpha = max_step(w.s, w.ds)
            .min(max_step(w.z, w.dz))
            .min(max_step(w.sb, w.dsb))
            .min(max_step(w.zb, w.dzb));
        let mut mu_aff = 0.0;
        for i in 0..p {
            mu_aff += (w.s[i] + alpha * w.ds[i]) * (w.z[i] + alpha * w.dz[i]);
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
            w.rc[i] = w.s[i] * w.z[i] + w.dsa[i] * w.dza[i] - sigma * mu;
        }
        for k in 0..nb {
            // dzb still holds the affine direction here.
            w.rcb[k] = w.sb[k] * w.zb[k] + w.dsba[k] * w.dzb[k] - sigma * mu;
        }
        direction(w, cons, n, p);
        let step = 0.99
            * max_step(w.s, w.ds)
                .min(max_step(w.z, w.dz))
                .min(max_step(w.sb, w.dsb))
                .min(max_step(w.zb, w.dzb));
        let step = step.min(1.0);
        for j in 0..n {
            u[j] += step * w.du[j];
        }
        for i in 0..p {
            w.s[i] = (w.s[i] + step * w.ds[i]).max(1e-300);
            w.z[i] = (w.z[i] + step * w.dz[i]).max(1e-300);
        }
        for k in 0..nb {
            w.sb[k] = (w.sb[k] + step * w.dsb[k]).max(1e-300);
            w.zb[k] = (w.zb[k] + step * w.dzb[k]).max(1e-300);
        }
    }
}

fn quad(h: &[f64], u: &[f64], n: usize) -> f64 {
    let mut acc = 0.0;
    for i in 0..n {
        acc += u[i] * dot(&h[i * n..(i + 1) * n], u);
    }
    acc
}

/// Cholesky with a growing diagonal shift on failure (the reduced matrix
/// is positive definite in exact arithmetic but can lose it to rounding).
/// [`cholesky`] writes only the lower triangle, so the strict upper
/// triangle and the saved diagonal restore the matrix for a retry.
fn factor(m: &mut [f64], diag: &mut [f64], n: usize) -> bool {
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

/// Newton direction for the current `rc`, `rcb`, with `m` factored.
fn direction<C: Constraints>(w: &mut Work<'_>, cons: &C, n: usize, p: usize) {
    // rhs = −rd − Jᵀ[(z∘rp − rc)/s] − (bound terms).
    for j in 0..n {
        w.du[j] = -w.rd[j];
    }
    for i in 0..p {
        let t = (w.z[i] * w.rp[i] - w.rc[i]) / w.s[i];
        let len = cons.row_len(i, n);
        for (d, j) in w.du[..len].iter_mut().zip(&w.jac[i * n..i * n + len]) {
            *d -= j * t;
        }
    }
    for k in 0..n {
        // Lower bound: ∇c = −e_k; upper bound: ∇c = +e_k.
        let tl = (w.zb[k] * w.rpb[k] - w.rcb[k]) / w.sb[k];
        let th = (w.zb[n + k] * w.rpb[n + k] - w.rcb[n + k]) / w.sb[n + k];
        w.du[k] += tl - th;
    }
    cholesky_solve(w.m, n, w.du);
    for i in 0..p {
        let len = cons.row_len(i, n);
        w.jdu[i] = dot(&w.jac[i * n..i * n + len], &w.du[..len]);
        w.dz[i] = (w.z[i] / w.s[i]) * (w.jdu[i] + w.rp[i]) - w.rc[i] / w.s[i];
        w.ds[i] = -(w.rc[i] + w.s[i] * w.dz[i]) / w.z[i];
    }
    for k in 0..n {
        for (idx, jd) in [(k, -w.du[k]), (n + k, w.du[k])] {
            w.dzb[idx] = (w.zb[idx] / w.sb[idx]) * (jd + w.rpb[idx]) - w.rcb[idx] / w.sb[idx];
            w.dsb[idx] = -(w.rcb[idx] + w.sb[idx] * w.dzb[idx]) / w.zb[idx];
        }
    }
}

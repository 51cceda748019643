//! The warm step's linear algebra: the Riccati factors of the cost alone,
//! the backward and forward passes over them, and the solve on an active
//! set (the unconstrained optimum, the responses, the Gram matrix and its
//! Cholesky), every index checked.

use super::super::work_areas::View;
use super::super::{Dynamics, Shape, Stages, cost_of};
use super::{MAX_ACTIVE, WarmAreas};
use crate::dense::dot;

/// The Riccati factors of the unconstrained problem: `P_N = Q_N`, then per
/// stage `R̃ = R + BᵀPB` (factored), `K = −R̃⁻¹(Mᵀ + BᵀPA)`,
/// `P ← Q + AᵀPA + (Mᵀ + BᵀPA)ᵀK`; and `P_{k+1}c`. Scratch from the
/// solve's areas. `false` if some `R̃` is not positive definite. It runs
/// when the key changes, not every step, so it is written for clarity
/// with every index checked.
#[inline(always)]
pub(super) fn factor<P: Stages>(
    prob: &P,
    s: Shape,
    dy: &Dynamics<'_>,
    a: &mut WarmAreas<'_>,
    v: &mut View<'_>,
) -> bool {
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    let at = |m: &[f64], i: usize| m.get(i).copied().unwrap_or(f64::NAN);
    let Some(last) = cost_of(prob, s, n) else {
        return false;
    };
    v.pm.copy_from_slice(last.q);
    for k in (0..n).rev() {
        let (Some(c), Some(gain), Some(chol), Some(pc)) = (
            cost_of(prob, s, k),
            a.gain.get_mut(k * nu * nx..(k + 1) * nu * nx),
            a.chol.get_mut(k * nu * nu..(k + 1) * nu * nu),
            a.pc.get_mut(k * nx..(k + 1) * nx),
        ) else {
            return false;
        };
        // PA, PB, Pc with P = P_{k+1}.
        for i in 0..nx {
            let row = |j: usize, m: &[f64], w: usize| -> f64 {
                (0..nx)
                    .map(|l| at(v.pm, i * nx + l) * at(m, l * w + j))
                    .sum()
            };
            for j in 0..nx {
                let x = row(j, dy.a, nx);
                set(v.pa, i * nx + j, x);
            }
            for j in 0..nu {
                let x = row(j, dy.b, nu);
                set(v.pb, i * nu + j, x);
            }
            set(pc, i, row(0, dy.c, 1));
        }
        // R̃ = R + BᵀPB, R̃ux = Mᵀ + BᵀPA.
        for i in 0..nu {
            for j in 0..nu {
                let bpb: f64 = (0..nx)
                    .map(|l| at(dy.b, l * nu + i) * at(v.pb, l * nu + j))
                    .sum();
                set(chol, i * nu + j, at(c.r, i * nu + j) + bpb);
            }
            for j in 0..nx {
                let bpa: f64 = (0..nx)
                    .map(|l| at(dy.b, l * nu + i) * at(v.pa, l * nx + j))
                    .sum();
                set(v.rux, i * nx + j, at(c.m, j * nu + i) + bpa);
            }
        }
        if !cholesky_checked(chol, nu) {
            return false;
        }
        // K = −R̃⁻¹R̃ux, column by column.
        for j in 0..nx {
            for i in 0..nu {
                let x = at(v.rux, i * nx + j);
                set(v.rt, i, x);
            }
            solve_checked(chol, nu, v.rt.get_mut(..nu).unwrap_or(&mut []));
            for i in 0..nu {
                set(gain, i * nx + j, -at(v.rt, i));
            }
        }
        // P_k = Q + AᵀPA + R̃uxᵀK, symmetrized.
        for i in 0..nx {
            for j in 0..nx {
                let apa: f64 = (0..nx)
                    .map(|l| at(dy.a, l * nx + i) * at(v.pa, l * nx + j))
                    .sum();
                let rk: f64 = (0..nu)
                    .map(|l| at(v.rux, l * nx + i) * at(gain, l * nx + j))
                    .sum();
                set(v.pn, i * nx + j, at(c.q, i * nx + j) + apa + rk);
            }
        }
        for i in 0..nx {
            for j in 0..nx {
                let x = 0.5 * (at(v.pn, i * nx + j) + at(v.pn, j * nx + i));
                set(v.pm, i * nx + j, x);
            }
        }
    }
    v.pm.iter().all(|x| x.is_finite())
}

/// `m[i] = x` if `i` is in range.
#[inline(always)]
pub(super) fn set(m: &mut [f64], i: usize, x: f64) {
    if let Some(slot) = m.get_mut(i) {
        *slot = x;
    }
}

/// One backward pass of linear terms `lx` (state, per stage) and `lu`
/// (input) over the cached factors, into the feedforward terms `ff`;
/// `offset` adds the dynamics' offset `c`; the terms above stage `top`
/// must be zero (a response), and with `top < N` so must the offset. Then `p_N = lx_N` and per stage
/// `t = p + P c`, `r = lu + Bᵀt`, `ff = −R̃⁻¹r`, `p ← lx + Aᵀt + Kᵀr`.
#[inline(always)]
pub(super) fn backward_pass(
    s: Shape,
    dy: &Dynamics<'_>,
    a: &mut WarmAreas<'_>,
    offset: bool,
    top: usize,
) {
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    // Above `top` every linear term is zero: so are the cost-to-go's
    // linear term and the feedforward terms (no offset then).
    if top >= n {
        if let Some(last) = a.lx.get(n * nx..(n + 1) * nx) {
            a.pv.copy_from_slice(last);
        }
    } else {
        a.pv.fill(0.0);
        if let Some(ff) = a.ff.get_mut((top + 1) * nu..) {
            ff.fill(0.0);
        }
    }
    for k in (0..n.min(top + 1)).rev() {
        let (Some(gain), Some(chol), Some(pc), Some(lx), Some(lu), Some(ff)) = (
            a.gain.get(k * nu * nx..(k + 1) * nu * nx),
            a.chol.get(k * nu * nu..(k + 1) * nu * nu),
            a.pc.get(k * nx..(k + 1) * nx),
            a.lx.get(k * nx..(k + 1) * nx),
            a.lu.get(k * nu..(k + 1) * nu),
            a.ff.get_mut(k * nu..(k + 1) * nu),
        ) else {
            return;
        };
        for ((t, p), c) in a.tv.iter_mut().zip(a.pv.iter()).zip(pc) {
            *t = if offset { p + c } else { *p };
        }
        for (j, r) in a.tu.iter_mut().enumerate() {
            let mut acc = lu.get(j).copied().unwrap_or(0.0);
            for (row, t) in dy.b.chunks_exact(nu).zip(a.tv.iter()) {
                acc += row.get(j).copied().unwrap_or(0.0) * t;
            }
            *r = acc;
        }
        for (f, r) in ff.iter_mut().zip(a.tu.iter()) {
            *f = -r;
        }
        solve_checked(chol, nu, ff);
        for (i, p) in a.pv.iter_mut().enumerate() {
            let mut acc = lx.get(i).copied().unwrap_or(0.0);
            for (row, t) in dy.a.chunks_exact(nx).zip(a.tv.iter()) {
                acc += row.get(i).copied().unwrap_or(0.0) * t;
            }
            for (row, r) in gain.chunks_exact(nx).zip(a.tu.iter()) {
                acc += row.get(i).copied().unwrap_or(0.0) * r;
            }
            *p = acc;
        }
    }
}

/// The forward pass `u_k = K_k ξ_k + ff_k`, `ξ_{k+1} = Aξ_k + Bu_k (+ c)`
/// from `x0` (zero when `x0` is empty) into `xs` and `us`, up to stage
/// `stop` (its state, and its input below N).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn forward_pass(
    s: Shape,
    dy: &Dynamics<'_>,
    gain: &[f64],
    ff: &[f64],
    x0: &[f64],
    xs: &mut [f64],
    us: &mut [f64],
    offset: bool,
    stop: usize,
) {
    let (nx, nu) = (s.nx, s.nu);
    let n = s.n.min(stop + 1);
    if let Some(first) = xs.get_mut(..nx) {
        for (i, x) in first.iter_mut().enumerate() {
            *x = x0.get(i).copied().unwrap_or(0.0);
        }
    }
    for k in 0..n {
        let (Some(g), Some(f)) = (
            gain.get(k * nu * nx..(k + 1) * nu * nx),
            ff.get(k * nu..(k + 1) * nu),
        ) else {
            return;
        };
        let (head, tail) = xs.split_at_mut(((k + 1) * nx).min(xs.len()));
        let (Some(xk), Some(next), Some(uk)) = (
            head.get(k * nx..),
            tail.get_mut(..nx),
            us.get_mut(k * nu..(k + 1) * nu),
        ) else {
            return;
        };
        for ((u, row), f) in uk.iter_mut().zip(g.chunks_exact(nx)).zip(f) {
            *u = f + dot(row, xk);
        }
        for (((x, arow), brow), c) in next
            .iter_mut()
            .zip(dy.a.chunks_exact(nx))
            .zip(dy.b.chunks_exact(nu))
            .zip(dy.c)
        {
            *x = dot(arow, xk) + dot(brow, uk) + if offset { *c } else { 0.0 };
        }
    }
}

/// The unconstrained optimum from `x0`, into `u0` and `x0s` (`to_x0s`) or
/// `u`: the cost's linear terms, and with `extra` the active constraints'
/// gradients weighted by `lam`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn unconstrained<P: Stages>(
    prob: &P,
    s: Shape,
    dy: &Dynamics<'_>,
    a: &mut WarmAreas<'_>,
    x0: &[f64],
    u: &mut [f64],
    to_x0s: bool,
    extra: bool,
) -> bool {
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    for k in 0..=n {
        let Some(c) = cost_of(prob, s, k) else {
            return false;
        };
        if let Some(lx) = a.lx.get_mut(k * nx..(k + 1) * nx) {
            lx.copy_from_slice(c.qv);
        }
        if k < n
            && let Some(lu) = a.lu.get_mut(k * nu..(k + 1) * nu)
        {
            lu.copy_from_slice(c.rv);
        }
    }
    if extra {
        let count = a.code.len().min(a.lam.len());
        for i in 0..count {
            let l = a.lam.get(i).copied().unwrap_or(0.0);
            if l == 0.0 {
                continue;
            }
            let k = a.stage.get(i).copied().unwrap_or(0.0) as usize;
            add_gradient(s, a, i, k, l);
        }
    }
    backward_pass(s, dy, a, true, s.n);
    if to_x0s {
        forward_pass(s, dy, a.gain, a.ff, x0, a.x0s, a.u0, true, n);
        a.u0.iter().all(|v| v.is_finite())
    } else {
        forward_pass(s, dy, a.gain, a.ff, x0, a.rx, u, true, n);
        u.iter().all(|v| v.is_finite())
    }
}

/// `lx_k, lu_k += weight · J_i` for active constraint `i` at stage `k`.
#[inline(always)]
pub(super) fn add_gradient(s: Shape, a: &mut WarmAreas<'_>, i: usize, k: usize, weight: f64) {
    let (nx, nu, nw) = (s.nx, s.nu, s.nx + s.nu);
    let Some(g) = a.grad.get(i * nw..(i + 1) * nw) else {
        return;
    };
    let (gx, gu) = g.split_at(nx.min(g.len()));
    if let Some(lx) = a.lx.get_mut(k * nx..(k + 1) * nx) {
        for (l, g) in lx.iter_mut().zip(gx) {
            *l += weight * g;
        }
    }
    if k < s.n
        && let Some(lu) = a.lu.get_mut(k * nu..(k + 1) * nu)
    {
        for (l, g) in lu.iter_mut().zip(gu) {
            *l += weight * g;
        }
    }
}

/// The multipliers of the `count` active constraints and the plan they
/// give, into `u` (which holds the linearization point `Ū` on entry), from
/// the unconstrained optimum `U₀` (in `u0`, `x0s`): the Gram matrix from one response
/// per constraint, its Cholesky, `λ = G⁻¹ r` with `r_a` the linearized
/// constraint's value at `U₀`, and the unconstrained solve with the
/// weighted gradients.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn solve_active<P: Stages>(
    prob: &P,
    s: Shape,
    dy: &Dynamics<'_>,
    a: &mut WarmAreas<'_>,
    x0: &[f64],
    u: &mut [f64],
    count: usize,
) -> bool {
    let (nx, nu, nw) = (s.nx, s.nu, s.nx + s.nu);
    a.lam.fill(0.0);
    if count == 0 {
        u.copy_from_slice(a.u0);
        return true;
    }
    // z_k(U) − z̄_k · J for constraint r, from states `xs` and inputs `us`.
    let linear = |a: &WarmAreas<'_>, r: usize, xs: &[f64], us: &[f64], base: Option<&[f64]>| {
        let kr = a.stage.get(r).copied().unwrap_or(0.0) as usize;
        let Some(g) = a.grad.get(r * nw..(r + 1) * nw) else {
            return f64::NAN;
        };
        let (gx, gu) = g.split_at(nx.min(g.len()));
        let x = xs.get(kr * nx..(kr + 1) * nx).unwrap_or(&[]);
        let mut v = match base {
            Some(xb) => {
                let xb = xb.get(kr * nx..(kr + 1) * nx).unwrap_or(&[]);
                gx.iter()
                    .zip(x)
                    .zip(xb)
                    .map(|((g, x), b)| g * (x - b))
                    .sum()
            }
            None => dot(gx, x),
        };
        if kr < s.n {
            v += dot(gu, us.get(kr * nu..(kr + 1) * nu).unwrap_or(&[]));
        }
        v
    };
    // The columns of G not current: constraints new to the set, and
    // curved ones, whose gradients moved with the point. G is symmetric, so
    // a column computed gives its row too.
    let last = (0..count)
        .map(|r| a.stage.get(r).copied().unwrap_or(0.0) as usize)
        .max()
        .unwrap_or(0);
    for b in 0..count {
        if a.fresh.get(b).is_some_and(|f| *f == 1.0) {
            continue;
        }
        // Response to constraint b: the homogeneous problem with its
        // gradient as the only linear term, up to the last active stage.
        a.lx.fill(0.0);
        a.lu.fill(0.0);
        let kb = a.stage.get(b).copied().unwrap_or(0.0) as usize;
        add_gradient(s, a, b, kb, 1.0);
        backward_pass(s, dy, a, false, kb);
        forward_pass(s, dy, a.gain, a.ff, &[], a.rx, a.ru, false, last);
        for r in 0..count {
            let v = -linear(a, r, a.rx, a.ru, None);
            set(a.gram, r * MAX_ACTIVE + b, v);
            set(a.gram, b * MAX_ACTIVE + r, v);
        }
        let linear_row = a.bent.get(b).is_some_and(|c| *c == 0.0);
        set(a.fresh, b, if linear_row { 1.0 } else { 0.0 });
    }
    // r_b = c_b(Ū) + J_b (z(U₀) − z̄): the input part against Ū's inputs.
    for b in 0..count {
        let kb = a.stage.get(b).copied().unwrap_or(0.0) as usize;
        let du = linear(a, b, a.x0s, a.u0, Some(a.xbar))
            - if kb < s.n {
                let g = a.grad.get(b * nw + nx..(b + 1) * nw).unwrap_or(&[]);
                dot(g, u.get(kb * nu..(kb + 1) * nu).unwrap_or(&[]))
            } else {
                0.0
            };
        let c = a.cbar.get(b).copied().unwrap_or(f64::NAN);
        set(a.lam, b, c + du);
    }
    for r in 0..count {
        for c in 0..count {
            let v = a.gram.get(r * MAX_ACTIVE + c).copied().unwrap_or(f64::NAN);
            set(a.gfac, r * count + c, v);
        }
    }
    let (Some(g), Some(lam)) = (a.gfac.get_mut(..count * count), a.lam.get_mut(..count)) else {
        return false;
    };
    if !cholesky_checked(g, count) {
        return false;
    }
    solve_checked(g, count, lam);
    if !lam.iter().all(|l| l.is_finite()) {
        return false;
    }
    unconstrained(prob, s, dy, a, x0, u, false, true)
}

/// [`cholesky`] for a size known only at run time, every index checked.
#[inline(always)]
pub(super) fn cholesky_checked(m: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = m.get(j * n + j).copied().unwrap_or(f64::NAN);
        for k in 0..j {
            let l = m.get(j * n + k).copied().unwrap_or(f64::NAN);
            d -= l * l;
        }
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let inv = 1.0 / crate::dense::sqrt(d);
        if let Some(slot) = m.get_mut(j * n + j) {
            *slot = inv;
        }
        for i in j + 1..n {
            let mut x = m.get(i * n + j).copied().unwrap_or(f64::NAN);
            for k in 0..j {
                x -= m.get(i * n + k).copied().unwrap_or(f64::NAN)
                    * m.get(j * n + k).copied().unwrap_or(f64::NAN);
            }
            if let Some(slot) = m.get_mut(i * n + j) {
                *slot = x * inv;
            }
        }
    }
    true
}

/// [`cholesky_solve`] with every index checked.
#[inline(always)]
pub(super) fn solve_checked(l: &[f64], n: usize, b: &mut [f64]) {
    let at = |i: usize, j: usize| l.get(i * n + j).copied().unwrap_or(f64::NAN);
    for i in 0..n {
        let mut v = b.get(i).copied().unwrap_or(f64::NAN);
        for k in 0..i {
            v -= at(i, k) * b.get(k).copied().unwrap_or(f64::NAN);
        }
        if let Some(slot) = b.get_mut(i) {
            *slot = v * at(i, i);
        }
    }
    for i in (0..n).rev() {
        let mut v = b.get(i).copied().unwrap_or(f64::NAN);
        for k in i + 1..n {
            v -= at(k, i) * b.get(k).copied().unwrap_or(f64::NAN);
        }
        if let Some(slot) = b.get_mut(i) {
            *slot = v * at(i, i);
        }
    }
}

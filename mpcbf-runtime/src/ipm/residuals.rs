//! What the iteration loop evaluates at an iterate: the states (a rollout
//! of the inputs), the constraints, the objective, and the per-stage
//! gradients of the Lagrangian and of the Newton system's right-hand side.

use super::kernels::{Generic, Kernels};
use super::pattern::{self, Masks, mask};
use super::work_areas::View;
use super::{
    Dynamics, Shape, Stages, cost_of, cut, dot_n, jac_row, single, single_code, stage_range,
    uses_single,
};
use crate::dense::{amax, dot};

/// `x_0 = x0`, `x_{k+1} = A x_k + B u_k + c`, for as many stages as `xs`
/// and `u` hold.
#[inline(always)]
pub fn rollout<const V: bool>(dy: &Dynamics<'_>, s: Shape, x0: &[f64], u: &[f64], xs: &mut [f64]) {
    rollout_with::<Generic, V>(dy, s, x0, u, xs, None, false);
}

/// [`rollout`], over the nonzeros of `A` and `B` with their masks, or by
/// the written-out kernel when `written` (`ipm::kernels`).
#[inline(always)]
pub(super) fn rollout_with<K: Kernels, const V: bool>(
    dy: &Dynamics<'_>,
    s: Shape,
    x0: &[f64],
    u: &[f64],
    xs: &mut [f64],
    masks: Option<&Masks<'_>>,
    written: bool,
) {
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
    for (k, next) in states.take(s.n).enumerate() {
        let (Some(uk), Some(dk)) = (inputs.next(), dy.at::<V>(k, nx, nu)) else {
            return;
        };
        if written && K::rollout(prev, uk, next) {
            prev = next;
            continue;
        }
        for (i, (((xi, a), b), c)) in next
            .iter_mut()
            .zip(dk.a.chunks_exact(nx))
            .zip(dk.b.chunks_exact(nu))
            .zip(dk.c)
            .enumerate()
        {
            let (ax, bu) = match masks {
                Some(m) => (
                    pattern::dot(mask(m.a_rows, i), a, prev),
                    pattern::dot(mask(m.b_rows, i), b, uk),
                ),
                None => (
                    if i < s.na { dot_n(a, prev, s.na) } else { 0.0 },
                    dot(b, uk),
                ),
            };
            *xi = c + ax + bu;
        }
        prev = next;
    }
}

/// Evaluates every stage's constraints; `false` if the stages' counts do
/// not fit the areas (they always do: the solve carved them from the
/// same counts). With `refresh` false, the constant rows
/// ([`Stages::constant_row`]) keep their Jacobian rows and single columns
/// from the last refresh.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn eval_all<P: Stages>(
    prob: &mut P,
    s: Shape,
    xs: &[f64],
    u: &[f64],
    c: &mut [f64],
    jac: &mut [f64],
    one: &mut [f64],
    refresh: bool,
) -> bool {
    let (nx, nu, nw) = (s.nx, s.nu, s.nx + s.nu);
    let (mut c, mut jac, mut one) = (c, jac, one);
    for k in 0..=s.n {
        let m = prob.count(k);
        let uk: &[f64] = if k < s.n {
            u.get(k * nu..(k + 1) * nu).unwrap_or(&[])
        } else {
            &[]
        };
        let (Some(xk), Some(ck), Some(jk), Some(ok)) = (
            xs.get(k * nx..(k + 1) * nx),
            cut(&mut c, m),
            cut(&mut jac, m * nw),
            cut(&mut one, m),
        ) else {
            return false;
        };
        prob.eval(k, xk, uk, ck, jk, refresh);
        if !uses_single(s) {
            continue;
        }
        // Rows one at a time, not zipped (see `riccati::direction`).
        let mut rows = jk.chunks_exact(nw);
        for (i, o) in ok.iter_mut().enumerate() {
            let Some(row) = rows.next() else {
                return false;
            };
            if refresh || !prob.constant_row(k, i) {
                *o = single_column(row, nx);
            }
        }
    }
    true
}

/// The column of a Jacobian row's only nonzero if it has exactly one and
/// that lies in its first `nx` entries (a NaN counts as nonzero), coded by
/// [`single_code`]. Counted without a branch per entry: almost every row
/// this runs on (state bounds) has one nonzero and is scanned in full
/// anyway.
#[inline(always)]
fn single_column(row: &[f64], nx: usize) -> f64 {
    let (mut col, mut count) = (usize::MAX, 0usize);
    for (j, v) in row.iter().enumerate() {
        let nonzero = *v != 0.0;
        count += nonzero as usize;
        col = if nonzero { j } else { col };
    }
    single_code((count == 1 && col < nx).then_some(col))
}

/// The largest entry of the linear cost terms, for a scale-aware tolerance.
#[inline(always)]
pub(super) fn cost_scale<P: Stages>(prob: &P, s: Shape) -> f64 {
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
pub(super) fn objective<P: Stages>(prob: &P, s: Shape, xs: &[f64], u: &[f64]) -> f64 {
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
pub(super) fn stage_gradients<P: Stages>(prob: &P, s: Shape, w: &mut View<'_>, u: &[f64]) -> bool {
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
    add_constraint_gradients(s, w.jac, w.one, |k| prob.count(k), w.z, w.gx0, w.gu0);
    true
}

/// `g_k += Σ_i t_i ∇c_{k,i}` over every stage, the state part into `gx` and
/// the input part into `gu`, with the weights `t`.
#[inline(always)]
pub(super) fn add_constraint_gradients(
    s: Shape,
    jac: &[f64],
    one: &[f64],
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
            if let Some(c) = single(s, one, i) {
                if let (Some(g), Some(r)) = (gxk.get_mut(c), rx.get(c)) {
                    *g += t * r;
                }
                continue;
            }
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
pub(super) fn newton_rhs(s: Shape, w: &mut View<'_>, counts: impl Fn(usize) -> usize) {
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
    add_constraint_gradients(s, w.jac, w.one, counts, w.jdu, w.gx, w.gu);
}

#[cfg(test)]
mod tests {
    use super::super::single_decode;
    use super::single_column;

    /// The single column of a row of 4 state and 2 input entries, decoded
    /// as the solver decodes it.
    fn col(row: [f64; 6]) -> Option<usize> {
        single_decode(single_column(&row, 4), 4)
    }

    #[test]
    fn a_row_is_single_only_with_one_nonzero_state_entry() {
        assert_eq!(col([0.0, 0.0, -3.0, 0.0, 0.0, 0.0]), Some(2));
        assert_eq!(col([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]), Some(0));
        // Two nonzeros, a nonzero input entry, or none at all: dense.
        assert_eq!(col([1.0, 0.0, 2.0, 0.0, 0.0, 0.0]), None);
        assert_eq!(col([0.0, 0.0, 0.0, 0.0, 0.0, 5.0]), None);
        assert_eq!(col([0.0, 1.0, 0.0, 0.0, 5.0, 0.0]), None);
        assert_eq!(col([0.0; 6]), None);
        // A NaN is an entry like any other: alone it is the single one (the
        // product then is NaN, as the dense row's would be), beside another
        // it makes the row dense.
        assert_eq!(col([0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]), Some(1));
        assert_eq!(col([1.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]), None);
        // −0.0 is a zero.
        assert_eq!(col([-0.0, 0.0, 0.0, 7.0, -0.0, 0.0]), Some(3));
    }
}

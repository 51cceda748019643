//! The Newton system, stage by stage. Its matrices are factored by a
//! backward Riccati recursion ([`factor`]); its right-hand side goes
//! through the adjoint recursion ([`backward`]), the same one that gives
//! the dual residual, and a forward rollout gives the direction.

use super::kernels::Kernels;
use super::pattern::{self, Masks, mask};
use super::products;
use super::residuals::newton_rhs;
use super::work_areas::View;
use super::{Dynamics, Shape, Stages, cost_of, dot_n, jac_row, single, stage_range};
use crate::dense::{cholesky, cholesky_solve, dot};

/// What one backward pass reads and writes: per-stage gradients `gx`
/// (`(N+1)·nx`) and `gu` (`N·nu`), the output `ρ` (`N·nu`), the adjoint
/// `λ` and a scratch of state length, and, for the Newton direction, the
/// Riccati gains.
pub(super) struct Gradients<'v> {
    gx: &'v [f64],
    gu: &'v [f64],
    rho: &'v mut [f64],
    lam: &'v mut [f64],
    tmp: &'v mut [f64],
    gains: Option<&'v [f64]>,
    masks: Option<Masks<'v>>,
}

impl<'v> Gradients<'v> {
    /// The dual residual: the Lagrangian's stage gradients `gx0`, `gu0`
    /// through the dynamics into `rd`.
    #[inline(always)]
    pub(super) fn of_lagrangian(w: &'v mut View<'_>, masked: bool) -> Self {
        Gradients {
            gx: w.gx0,
            gu: w.gu0,
            rho: w.rd,
            lam: w.v1,
            tmp: w.v2,
            gains: None,
            masks: pattern::masks(masked, w.mar, w.mac, w.mbr, w.mbc),
        }
    }

    /// The gradient in the inputs of `zᵀc`: the constraints' stage
    /// gradients weighted by their duals, left in `gx`, `gu`, through the
    /// dynamics into `kk` (`ipm::farkas`).
    #[inline(always)]
    pub(super) fn of_constraints(w: &'v mut View<'_>, masked: bool) -> Self {
        Gradients {
            gx: w.gx,
            gu: w.gu,
            rho: w.kk,
            lam: w.v1,
            tmp: w.v2,
            gains: None,
            masks: pattern::masks(masked, w.mar, w.mac, w.mbr, w.mbc),
        }
    }

    /// The Newton direction's affine terms: the right-hand side `gx`, `gu`
    /// with the closed loop's gains, into `kk` (still to be multiplied by
    /// `−R̃uu⁻¹`).
    #[inline(always)]
    fn of_newton_rhs(w: &'v mut View<'_>, masked: bool) -> Self {
        Gradients {
            gx: w.gx,
            gu: w.gu,
            rho: w.kk,
            lam: w.v1,
            tmp: w.v2,
            gains: Some(w.gain),
            masks: pattern::masks(masked, w.mar, w.mac, w.mbr, w.mbc),
        }
    }
}

/// The adjoint recursion through the dynamics, shared by the dual residual
/// and the Newton direction: `λ_N = gx_N`, `ρ_k = gu_k + Bᵀλ_{k+1}`, and
/// `λ_k = gx_k + Aᵀλ_{k+1} (+ K_kᵀρ_k with gains)`. Without gains `ρ` is
/// the gradient in the inputs of a sum of stage terms with these per-stage
/// gradients; with them it is the Riccati recursion's affine term. With
/// `written` the products with `A` and `B` are the model's kernels
/// (`ipm::kernels`).
#[inline(always)]
pub(super) fn backward<K: Kernels, const V: bool>(
    dy: &Dynamics<'_>,
    s: Shape,
    g: Gradients<'_>,
    written: bool,
) -> bool {
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    let Gradients {
        gx,
        gu,
        rho,
        lam,
        tmp,
        gains,
        masks,
    } = g;
    let Some(last) = gx.get(n * nx..(n + 1) * nx) else {
        return false;
    };
    lam.copy_from_slice(last);
    for k in (0..n).rev() {
        let Some(dk) = dy.at::<V>(k, nx, nu) else {
            return false;
        };
        let (Some(guk), Some(rk)) = (
            gu.get(k * nu..(k + 1) * nu),
            rho.get_mut(k * nu..(k + 1) * nu),
        ) else {
            return false;
        };
        if !(written && K::adjoint_u(guk, lam, rk)) {
            for (j, (r, g)) in rk.iter_mut().zip(guk).enumerate() {
                *r = match &masks {
                    Some(m) => pattern::col_dot(*g, mask(m.b_cols, j), dk.b, nu, j, lam),
                    None => {
                        let mut v = *g;
                        for i in 0..nx {
                            v += dk.b[i * nu + j] * lam[i];
                        }
                        v
                    }
                };
            }
        }
        if k > 0 {
            let Some(gxk) = gx.get(k * nx..(k + 1) * nx) else {
                return false;
            };
            let gain = match gains {
                Some(all) => match all.get(k * nu * nx..(k + 1) * nu * nx) {
                    Some(g) => Some(g),
                    None => return false,
                },
                None => None,
            };
            if written && K::adjoint_x(gxk, lam, tmp) {
                if let Some(gain) = gain {
                    for (j, t) in tmp.iter_mut().enumerate() {
                        *t = plus_gain_term(*t, gain, rk, j, nx);
                    }
                }
                lam.copy_from_slice(tmp);
                continue;
            }
            for (j, (t, g)) in tmp.iter_mut().zip(gxk).enumerate() {
                let mut v = match &masks {
                    Some(m) => pattern::col_dot(*g, mask(m.a_cols, j), dk.a, nx, j, lam),
                    None => {
                        let mut v = *g;
                        if j < s.na {
                            for i in 0..s.na {
                                v += dk.a[i * nx + j] * lam[i];
                            }
                        }
                        v
                    }
                };
                if let Some(gain) = gain {
                    v = plus_gain_term(v, gain, rk, j, nx);
                }
                *t = v;
            }
            lam.copy_from_slice(tmp);
        }
    }
    true
}

/// `v + Σ_a K[a][j]·ρ_a`: column `j`'s term of `Kᵀρ` added to `v` (the
/// adjoint recursion's gains, after the product with `A`, either one).
#[inline(always)]
fn plus_gain_term(mut v: f64, gain: &[f64], rho: &[f64], j: usize, nx: usize) -> f64 {
    for (a, r) in rho.iter().enumerate() {
        v += gain[a * nx + j] * r;
    }
    v
}

/// The backward Riccati recursion of the Newton system's matrices: for
/// every stage the factor of `R̃uu_k` and the gain `K_k = −R̃uu⁻¹R̃ux`.
#[inline(always)]
pub(super) fn factor<P: Stages, const V: bool>(
    dy: &Dynamics<'_>,
    prob: &mut P,
    s: Shape,
    w: &mut View<'_>,
    p: usize,
    written: bool,
) -> bool {
    let (nx, nu, n) = (s.nx, s.nu, s.n);
    // Compile-time for a generated model, so only one form is compiled in.
    let sparse = pattern::sparse(s);
    let mut off = p.saturating_sub(prob.count(n));
    // P_N = Q̃_N.
    if !stage_hessian(prob, s, w, n, off) {
        return false;
    }
    w.pm.copy_from_slice(w.qt);
    for k in (0..n).rev() {
        let Some(dk) = dy.at::<V>(k, nx, nu) else {
            return false;
        };
        off = off.saturating_sub(prob.count(k));
        if !stage_hessian(prob, s, w, k, off) {
            return false;
        }
        // Varying dynamics have a pattern per stage; time-invariant ones
        // got theirs once per solve.
        if sparse && V {
            pattern::build(dk.a, dk.b, s, w.mar, w.mac, w.mbr, w.mbc);
        }
        let masks = pattern::masks(sparse, w.mar, w.mac, w.mbr, w.mbc);
        // PA = P A (zero beyond column na), PB = P B.
        if !(written && P::Kernels::pa_pb(w.pm, w.pa, w.pb)) {
            products::pa_pb(masks.as_ref(), dk.a, dk.b, s, w.pm, w.pa, w.pb);
        }
        let (Some(ruu), Some(gain)) = (
            w.ruu.get_mut(k * nu * nu..(k + 1) * nu * nu),
            w.gain.get_mut(k * nu * nx..(k + 1) * nu * nx),
        ) else {
            return false;
        };
        // R̃uu = R̃ + BᵀPB, R̃ux = M̃ᵀ + BᵀPA.
        if !(written && P::Kernels::ruu_rux(w.rt, w.mt, w.pb, w.pa, ruu, w.rux)) {
            products::ruu_rux(masks.as_ref(), dk.b, s, w.rt, w.mt, w.pb, w.pa, ruu, w.rux);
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
        w.pn.copy_from_slice(w.qt);
        if !(written && P::Kernels::add_apa(w.pa, w.pn)) {
            products::add_apa(masks.as_ref(), dk.a, s, w.pa, w.pn);
        }
        for i in 0..nx {
            for j in 0..nx {
                let mut v = w.pn[i * nx + j];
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
pub(super) fn stage_hessian<P: Stages>(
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
        // A state bound adds one diagonal entry.
        if let Some(c) = single(s, w.one, i) {
            if let (Some(r), Some(q)) = (rx.get(c), w.qt.get_mut(c * nx + c)) {
                *q += d * r * r;
            }
            continue;
        }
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
pub(super) fn direction<P: Stages, const V: bool>(
    dy: &Dynamics<'_>,
    prob: &P,
    s: Shape,
    w: &mut View<'_>,
    p: usize,
    written: bool,
) -> bool {
    let (nx, nu, n, nv) = (s.nx, s.nu, s.n, s.n * s.nu);
    newton_rhs(s, w, |k| prob.count(k));
    // Backward: p_N = g_N; ρ_k = g_u,k + Bᵀp_{k+1};
    // p_k = g_x,k + Aᵀp_{k+1} + K_kᵀρ_k; then k_k = −R̃uu⁻¹ρ_k.
    if !backward::<P::Kernels, V>(
        dy,
        s,
        Gradients::of_newton_rhs(w, pattern::whole::<V>(s)),
        written,
    ) {
        return false;
    }
    for k in 0..n {
        let (Some(rho), Some(ruu)) = (
            w.kk.get_mut(k * nu..(k + 1) * nu),
            w.ruu.get(k * nu * nu..(k + 1) * nu * nu),
        ) else {
            return false;
        };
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
        for (k, next) in states.take(n).enumerate() {
            let (Some(gain), Some(kk), Some(du), Some(dk)) =
                (gains.next(), kks.next(), dus.next(), dy.at::<V>(k, nx, nu))
            else {
                return false;
            };
            for ((d, kk), g) in du.iter_mut().zip(kk).zip(gain.chunks_exact(nx)) {
                *d = kk + dot(g, dx);
            }
            if written && P::Kernels::forward(dx, du, next) {
                dx = next;
                continue;
            }
            let masked = pattern::whole::<V>(s);
            for (i, ((x, a), b)) in next
                .iter_mut()
                .zip(dk.a.chunks_exact(nx))
                .zip(dk.b.chunks_exact(nu))
                .enumerate()
            {
                *x = if masked {
                    pattern::dot(mask(w.mar, i), a, dx) + pattern::dot(mask(w.mbr, i), b, du)
                } else {
                    let ax = if i < s.na { dot_n(a, dx, s.na) } else { 0.0 };
                    ax + dot(b, du)
                };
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
            let jd = match (single(s, w.one, i), du) {
                (Some(c), _) => match (rx.get(c), dx.get(c)) {
                    (Some(r), Some(x)) => r * x,
                    _ => return false,
                },
                (None, Some(du)) => dot(rx, dx) + dot(ru, du),
                (None, None) => dot(rx, dx),
            };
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
pub(super) fn factor_spd(m: &mut [f64], diag: &mut [f64], n: usize) -> bool {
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

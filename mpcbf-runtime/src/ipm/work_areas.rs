//! The work areas of one solve, each exactly as long as the shape says.
//! Carving them at the start of the solve lets the compiler see every
//! length: with a compile-time shape (generated models) the index checks
//! in the loops fold away, so the step path has no panic in it.

use super::Shape;
use crate::layout::layout;

/// The sizes a solve's areas depend on: the (augmented) state and input
/// dimensions, the horizon and the general constraints of this solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SolveSizes {
    /// States.
    pub nx: usize,
    /// Inputs.
    pub nu: usize,
    /// Horizon N.
    pub n: usize,
    /// General constraints of this solve (at most the shape's).
    pub p: usize,
}

impl SolveSizes {
    /// The sizes of a solve with `p` constraints.
    #[inline(always)]
    pub const fn of(s: Shape, p: usize) -> Self {
        SolveSizes {
            nx: s.nx,
            nu: s.nu,
            n: s.n,
            p,
        }
    }
}

layout! {
    /// The areas of one solve. Index `k` of a bound area is the lower bound
    /// of input entry `k` (of `N·nu`), index `N·nu + k` its upper bound.
    /// `c`, `xs`, `sl`, `z` and `zb` come first: [`super::Work`] reads them
    /// after the solve.
    pub struct View<'a>, offsets ViewAt, sizes SolveSizes { nx, nu, n, p } {
        /// Constraint values `c_{k,i}`, stage by stage.
        c: p,
        /// The states `x_0 … x_N` of the iterate's rollout.
        xs: (n + 1) * nx,
        /// Slacks `s` of the general constraints.
        sl: p,
        /// Duals `z` of the general constraints.
        z: p,
        /// Duals of the input bounds.
        zb: 2 * n * nu,
        /// Constraint Jacobian, one row of `nx + nu` per constraint.
        jac: p * (nx + nu),
        /// Per row of `jac`, the column of its only nonzero when it has
        /// exactly one and that lies in the state part (a state bound), as
        /// bits (`ipm::single_code`): such rows cost one product instead of
        /// a dense row's.
        one: p,
        /// Primal residual `c + s`.
        rp: p,
        /// Complementarity residual (predictor `s∘z`, corrector with `σμ`).
        rc: p,
        /// Slack step.
        ds: p,
        /// Dual step.
        dz: p,
        /// The predictor's slack step, kept for the corrector.
        dsa: p,
        /// The predictor's dual step, kept for the corrector.
        dza: p,
        /// `J Δ(x, u)` per constraint; first the Newton right-hand side's weights.
        jdu: p,
        /// `1/s`, computed once per iteration (a division costs several
        /// multiplications' time).
        is: p,
        /// `z/s`.
        zs: p,
        /// `1/z`.
        iz: p,
        /// Slacks of the input bounds.
        sb: 2 * n * nu,
        /// Primal residuals of the bounds.
        rpb: 2 * n * nu,
        /// Complementarity residuals of the bounds.
        rcb: 2 * n * nu,
        /// Bound slack step.
        dsb: 2 * n * nu,
        /// Bound dual step.
        dzb: 2 * n * nu,
        /// The predictor's bound slack step.
        dsba: 2 * n * nu,
        /// `1/s` of the bounds.
        isb: 2 * n * nu,
        /// `z/s` of the bounds.
        zsb: 2 * n * nu,
        /// `1/z` of the bounds.
        izb: 2 * n * nu,
        /// Input step `Δu`.
        du: n * nu,
        /// Dual residual: the Lagrangian's gradient in the inputs.
        rd: n * nu,
        /// Newton right-hand side, input part, per stage.
        gu: n * nu,
        /// Feedforward terms `k_k` of the direction.
        kk: n * nu,
        /// Lagrangian gradient, input part, per stage.
        gu0: n * nu,
        /// State step `Δx_0 … Δx_N`.
        dxs: (n + 1) * nx,
        /// Newton right-hand side, state part, per stage.
        gx: (n + 1) * nx,
        /// Lagrangian gradient, state part, per stage.
        gx0: (n + 1) * nx,
        /// Riccati gains `K_k`, `nu × nx` each.
        gain: n * nu * nx,
        /// Cholesky factors of `R̃uu_k`, with `1/L_ii` on the diagonal.
        ruu: n * nu * nu,
        /// The cost-to-go matrix `P_{k+1}`.
        pm: nx * nx,
        /// `P A`.
        pa: nx * nx,
        /// The stage's `Q̃`.
        qt: nx * nx,
        /// The next `P`, before symmetrizing.
        pn: nx * nx,
        /// `P B`.
        pb: nx * nu,
        /// The stage's `M̃`.
        mt: nx * nu,
        /// `R̃ux`.
        rux: nu * nx,
        /// The stage's `R̃`.
        rt: nu * nu,
        /// The diagonal of `R̃uu` saved for a shifted retry.
        diag: nu * nu,
        /// Scratch of state length (the adjoint `λ`).
        v1: nx,
        /// Scratch of state length.
        v2: nx,
        /// Row masks of `A` (`ipm::pattern`).
        mar: nx,
        /// Column masks of `A`.
        mac: nx,
        /// Row masks of `B`.
        mbr: nx,
        /// Column masks of `B`.
        mbc: nu,
    }
}

/// Floats of scratch memory for a problem of this shape.
pub const fn work_len(s: Shape) -> usize {
    View::len(SolveSizes::of(s, s.p))
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::layout::tests::{agrees, offset};

    #[test]
    fn the_length_the_carving_and_the_offsets_agree() {
        for (nx, nu, n, p) in [(1, 1, 1, 0), (3, 1, 10, 31), (16, 4, 20, 521), (2, 3, 7, 5)] {
            let sizes = SolveSizes { nx, nu, n, p };
            let at = View::at(sizes);
            let ranges = [
                at.c, at.xs, at.sl, at.z, at.zb, at.jac, at.one, at.rp, at.rc, at.ds, at.dz,
                at.dsa, at.dza, at.jdu, at.is, at.zs, at.iz, at.sb, at.rpb, at.rcb, at.dsb, at.dzb,
                at.dsba, at.isb, at.zsb, at.izb, at.du, at.rd, at.gu, at.kk, at.gu0, at.dxs, at.gx,
                at.gx0, at.gain, at.ruu, at.pm, at.pa, at.qt, at.pn, at.pb, at.mt, at.rux, at.rt,
                at.diag, at.v1, at.v2, at.mar, at.mac, at.mbr, at.mbc,
            ];
            agrees(View::len(sizes), &ranges, |buf| {
                let whole = buf.as_ptr();
                let (v, rest) = View::carve(buf, sizes)?;
                let areas = [
                    &*v.c, &*v.xs, &*v.sl, &*v.z, &*v.zb, &*v.jac, &*v.one, &*v.rp, &*v.rc, &*v.ds,
                    &*v.dz, &*v.dsa, &*v.dza, &*v.jdu, &*v.is, &*v.zs, &*v.iz, &*v.sb, &*v.rpb,
                    &*v.rcb, &*v.dsb, &*v.dzb, &*v.dsba, &*v.isb, &*v.zsb, &*v.izb, &*v.du, &*v.rd,
                    &*v.gu, &*v.kk, &*v.gu0, &*v.dxs, &*v.gx, &*v.gx0, &*v.gain, &*v.ruu, &*v.pm,
                    &*v.pa, &*v.qt, &*v.pn, &*v.pb, &*v.mt, &*v.rux, &*v.rt, &*v.diag, &*v.v1,
                    &*v.v2, &*v.mar, &*v.mac, &*v.mbr, &*v.mbc,
                ];
                Some((areas.iter().map(|a| offset(whole, a)).collect(), rest.len()))
            });
        }
    }

    #[test]
    fn work_len_is_the_view_at_the_shapes_constraints() {
        let s = Shape {
            nx: 5,
            nu: 2,
            n: 12,
            p: 40,
            na: 3,
        };
        assert_eq!(work_len(s), View::len(SolveSizes::of(s, 40)));
        assert!(View::len(SolveSizes::of(s, 39)) < work_len(s));
    }
}

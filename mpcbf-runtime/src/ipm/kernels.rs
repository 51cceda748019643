//! The solver's products with time-invariant dynamics, as a solver
//! generated for one model writes them out ([`Kernels`]).
//!
//! The generic products ([`super::products`], the rollouts and the adjoint
//! recursion) read `A` and `B` from memory on every pass. A generated model
//! knows both at build time, so `mpcbf-codegen` emits each product as
//! straight-line code over fixed-size arrays with the entries as literals:
//! zero entries drop out, entries equal to one are additions. Every sum
//! keeps the generic code's terms in the generic code's order, starting
//! from the same value, so the two agree to the bit, up to the sign of an
//! exact zero (a skipped term is a product with an exact zero); the
//! closed loops are compared in `tests/tests/solver.rs`.
//!
//! A kernel returns `false` when it was not written (the [`Generic`]
//! defaults) or its slices have other lengths than it was written for;
//! the solver then runs the generic product. [`super::solve`] uses the
//! kernels only for time-invariant dynamics that [`Kernels::matches`]
//! confirms, entry by entry once per solve, are the ones they were written
//! for: handed other matrices, the solver stays correct.

/// Products with a model's fixed `A`, `B`, `c` in the solver's state
/// `ξ` (`A` zero outside its leading `na × na` block). Row-major slices,
/// the lengths of the solver's [`super::Shape`].
pub trait Kernels {
    /// Whether the kernels are written out; the solver asks nothing else
    /// of a type without them.
    const WRITTEN: bool = false;

    /// Whether `a`, `b`, `c` are exactly the matrices the kernels hold.
    #[inline(always)]
    fn matches(a: &[f64], b: &[f64], c: &[f64]) -> bool {
        let _ = (a, b, c);
        false
    }

    /// `next = c + A x + B u` (the rollout of one stage).
    #[inline(always)]
    fn rollout(x: &[f64], u: &[f64], next: &mut [f64]) -> bool {
        let _ = (x, u, next);
        false
    }

    /// `next = A dx + B du` (the Newton direction's forward pass).
    #[inline(always)]
    fn forward(dx: &[f64], du: &[f64], next: &mut [f64]) -> bool {
        let _ = (dx, du, next);
        false
    }

    /// `out = gu + Bᵀλ` (the adjoint recursion's input gradient).
    #[inline(always)]
    fn adjoint_u(gu: &[f64], lam: &[f64], out: &mut [f64]) -> bool {
        let _ = (gu, lam, out);
        false
    }

    /// `out = gx + Aᵀλ` (the adjoint recursion's state gradient, before
    /// the gains' term).
    #[inline(always)]
    fn adjoint_x(gx: &[f64], lam: &[f64], out: &mut [f64]) -> bool {
        let _ = (gx, lam, out);
        false
    }

    /// `pa = P A` (zero beyond column `na`) and `pb = P B`.
    #[inline(always)]
    fn pa_pb(pm: &[f64], pa: &mut [f64], pb: &mut [f64]) -> bool {
        let _ = (pm, pa, pb);
        false
    }

    /// `ruu = R̃ + BᵀPB` and `rux = M̃ᵀ + BᵀPA`.
    #[inline(always)]
    fn ruu_rux(
        rt: &[f64],
        mt: &[f64],
        pb: &[f64],
        pa: &[f64],
        ruu: &mut [f64],
        rux: &mut [f64],
    ) -> bool {
        let _ = (rt, mt, pb, pa, ruu, rux);
        false
    }

    /// `pn += AᵀPA` on the leading `na × na` block.
    #[inline(always)]
    fn add_apa(pa: &[f64], pn: &mut [f64]) -> bool {
        let _ = (pa, pn);
        false
    }

    /// The curvature correction of the model's safe-set rows,
    /// `hxx += Σ_i w_i ∇²(−g_i)` over the rows kept exactly (concave), with
    /// `w` the stage's safe-set duals and `hxx` the stage's `ξ × ξ` block.
    /// Written out when every concave row's Hessian is a constant, known at
    /// build time: the rows without curvature have no term and the others'
    /// entries are literals. Unlike the products above it does not depend
    /// on the dynamics, only on the safe set the kernels were generated
    /// with (`subproblem::Subproblem::add_hessian` calls it).
    #[inline(always)]
    fn add_curvature(w: &[f64], hxx: &mut [f64]) -> bool {
        let _ = (w, hxx);
        false
    }
}

/// No kernels: every product is the generic one. The interpreted model's,
/// nonlinear models' (whose dynamics change along the horizon) and any
/// hand-written model's choice.
#[derive(Debug, Clone, Copy, Default)]
pub struct Generic;

impl Kernels for Generic {}

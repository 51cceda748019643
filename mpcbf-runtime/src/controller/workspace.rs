//! The controller's workspace: its areas, declared once (length, carving
//! and offsets come from this one table), and the solver's shape.

use crate::layout::layout;
use crate::model::Dims;
use crate::subproblem::{max_constraints, xi_len};

/// The sizes the controller's areas depend on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControllerSizes {
    /// States.
    pub nx: usize,
    /// Inputs.
    pub nu: usize,
    /// Horizon N.
    pub n: usize,
    /// Safe-set constraints.
    pub ns: usize,
    /// General constraints of one subproblem at most.
    pub pmax: usize,
    /// Stages of dynamics the subproblem holds: 1 for a linear model, N for
    /// a nonlinear one, linearized at every stage of the reference.
    pub ds: usize,
    /// The solver's state length, `ξ` ([`xi_len`]).
    pub xi: usize,
    /// Terminal sets.
    pub sets: usize,
    /// The warm step's memory ([`crate::ipm::warm_len`]); none for a
    /// nonlinear model, whose dynamics change every round.
    pub warm: usize,
}

impl ControllerSizes {
    /// The sizes for a model's dimensions.
    #[inline(always)]
    pub const fn of(d: Dims) -> Self {
        ControllerSizes {
            nx: d.nx,
            nu: d.nu,
            n: d.horizon,
            ns: d.n_safe,
            pmax: max_constraints(d),
            ds: if d.nonlinear { d.horizon } else { 1 },
            xi: xi_len(d),
            sets: d.n_sets,
            warm: if d.nonlinear {
                0
            } else {
                crate::ipm::warm_len(crate::subproblem::shape(d))
            },
        }
    }
}

layout! {
    /// The controller's areas. `ξ = (x, u_prev)` is the solver's state.
    pub struct Areas<'w>, offsets AreasAt, sizes ControllerSizes { nx, nu, n, ns, pmax, ds, xi, sets, warm } {
        /// The augmented dynamics `ξ⁺ = Ā ξ + B̄ u + c̄`: `Ā`, once for a
        /// linear model, per stage for a nonlinear one.
        abar: ds * xi * xi,
        /// `B̄`.
        bbar: ds * xi * nu,
        /// `c̄`.
        cbar: ds * xi,
        /// A Jacobian `∂f/∂x` at one stage of the reference.
        jac_a: nx * nx,
        /// A Jacobian `∂f/∂u` at one stage of the reference.
        jac_b: nx * nu,
        /// `ξ_0`.
        xi0: xi,
        /// Stage costs `Q̃` of the three kinds of stage (first, middle, last).
        cost_q: 3 * xi * xi,
        /// Stage costs `M̃` of the first and the middle stages.
        cost_m: 2 * xi * nu,
        /// Stage costs `R̃` of the first and the middle stages.
        cost_r: 2 * nu * nu,
        /// Linear state terms, per stage `0 … N`: with a reference
        /// ([`crate::Controller::set_reference`]) each stage tracks its own
        /// state.
        cost_qv: (n + 1) * xi,
        /// Linear input terms, per stage.
        cost_rv: n * nu,
        /// `F_N`: `x_N = F_N U + e_N` (`nx × N·nu`), for the reachability test.
        f_n: nx * n * nu,
        /// `e_N`, the free response.
        e_n: nx,
        /// Per terminal set, the direction that last proved it out of reach
        /// (zero: none), where the next step's reachability test starts.
        sep: sets * nx,
        /// The solver's inputs `U`.
        u: n * nu,
        /// The warm start.
        warm: n * nu,
        /// The best verified candidate of this step.
        best: n * nu,
        /// The verified plan.
        plan: n * nu,
        /// The current set's best verified candidate.
        cand: n * nu,
        /// Lower bounds of `U`.
        lo: n * nu,
        /// Upper bounds of `U`.
        hi: n * nu,
        /// The plan's states `x_0 … x_N`.
        plan_x: (n + 1) * nx,
        /// The candidate's states.
        cand_x: (n + 1) * nx,
        /// The best candidate's states.
        best_x: (n + 1) * nx,
        /// The linearization reference `r_0 … r_N`.
        ref_x: (n + 1) * nx,
        /// Tangent halfspaces `aᵀx + b ≤ 0` at the reference: `a`.
        lin_a: n * ns * nx,
        /// Their `b`.
        lin_b: n * ns,
        /// With a tube: each safe-set constraint's tightening at stages
        /// 1 … N, evaluated at the reference.
        tight: n * ns,
        /// Each safe-set constraint's class ([`crate::subproblem::Class`]) as a code.
        class: ns,
        /// The gradient of each affine safe-set constraint.
        aff_a: ns * nx,
        /// The constant of each affine safe-set constraint.
        aff_b: ns,
        /// The constant Hessian of each quadratic safe-set constraint.
        hess_c: ns * nx * nx,
        /// The slacks of the solve that made the plan.
        plan_s: pmax,
        /// Its constraint duals.
        plan_z: pmax,
        /// Its bound duals.
        plan_zb: 2 * n * nu,
        /// The plan's slacks shifted one stage, for the next warm start.
        warm_s: pmax,
        /// The plan's duals shifted one stage.
        warm_z: pmax,
        /// The plan's bound duals shifted one stage.
        warm_zb: 2 * n * nu,
        /// Safe-set values.
        g: ns,
        /// A safe-set Hessian.
        hess: nx * nx,
        /// Scratch of state length.
        v1: nx,
        /// Scratch of state length.
        v2: nx,
        /// Scratch of state length (a gradient).
        v3: nx,
        /// Scratch of state length (a predicted state).
        v4: nx,
        /// The state of this step.
        x_now: nx,
        /// The input applied at the last step.
        u_prev: nu,
        /// Scratch of input length.
        u_tmp: nu,
        /// The state this step's stage costs track: the goal, or the center
        /// of the next island on the route.
        target: nx,
        /// Its equilibrium input.
        target_u: nu,
        /// The reference's states `x_ref,0 … x_ref,N`
        /// ([`crate::Controller::set_reference`]).
        xref: (n + 1) * nx,
        /// The reference's inputs `u_ref,0 … u_ref,N−1`.
        uref: n * nu,
        /// The warm step's cached factors and active set
        /// ([`crate::ipm::warm_step`]).
        warm_cache: warm,
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::layout::tests::{agrees, offset};

    #[test]
    fn the_length_the_carving_and_the_offsets_agree() {
        for (nx, nu, n, ns, pmax, ds, xi, sets, warm) in [
            (1, 1, 1, 0, 1, 1, 2, 1, 0),
            (2, 1, 10, 3, 31, 1, 3, 2, 700),
            (2, 1, 10, 3, 31, 10, 3, 3, 0),
            (12, 4, 20, 25, 521, 1, 16, 3, 3000),
            (12, 4, 20, 25, 521, 1, 12, 40, 1),
        ] {
            let sizes = ControllerSizes {
                nx,
                nu,
                n,
                ns,
                pmax,
                ds,
                xi,
                sets,
                warm,
            };
            let at = Areas::at(sizes);
            let ranges = [
                at.abar,
                at.bbar,
                at.cbar,
                at.jac_a,
                at.jac_b,
                at.xi0,
                at.cost_q,
                at.cost_m,
                at.cost_r,
                at.cost_qv,
                at.cost_rv,
                at.f_n,
                at.e_n,
                at.sep,
                at.u,
                at.warm,
                at.best,
                at.plan,
                at.cand,
                at.lo,
                at.hi,
                at.plan_x,
                at.cand_x,
                at.best_x,
                at.ref_x,
                at.lin_a,
                at.lin_b,
                at.tight,
                at.class,
                at.aff_a,
                at.aff_b,
                at.hess_c,
                at.plan_s,
                at.plan_z,
                at.plan_zb,
                at.warm_s,
                at.warm_z,
                at.warm_zb,
                at.g,
                at.hess,
                at.v1,
                at.v2,
                at.v3,
                at.v4,
                at.x_now,
                at.u_prev,
                at.u_tmp,
                at.target,
                at.target_u,
                at.xref,
                at.uref,
                at.warm_cache,
            ];
            agrees(Areas::len(sizes), &ranges, |buf| {
                let whole = buf.as_ptr();
                let (a, rest) = Areas::carve(buf, sizes)?;
                let areas = [
                    &*a.abar,
                    &*a.bbar,
                    &*a.cbar,
                    &*a.jac_a,
                    &*a.jac_b,
                    &*a.xi0,
                    &*a.cost_q,
                    &*a.cost_m,
                    &*a.cost_r,
                    &*a.cost_qv,
                    &*a.cost_rv,
                    &*a.f_n,
                    &*a.e_n,
                    &*a.sep,
                    &*a.u,
                    &*a.warm,
                    &*a.best,
                    &*a.plan,
                    &*a.cand,
                    &*a.lo,
                    &*a.hi,
                    &*a.plan_x,
                    &*a.cand_x,
                    &*a.best_x,
                    &*a.ref_x,
                    &*a.lin_a,
                    &*a.lin_b,
                    &*a.tight,
                    &*a.class,
                    &*a.aff_a,
                    &*a.aff_b,
                    &*a.hess_c,
                    &*a.plan_s,
                    &*a.plan_z,
                    &*a.plan_zb,
                    &*a.warm_s,
                    &*a.warm_z,
                    &*a.warm_zb,
                    &*a.g,
                    &*a.hess,
                    &*a.v1,
                    &*a.v2,
                    &*a.v3,
                    &*a.v4,
                    &*a.x_now,
                    &*a.u_prev,
                    &*a.u_tmp,
                    &*a.target,
                    &*a.target_u,
                    &*a.xref,
                    &*a.uref,
                    &*a.warm_cache,
                ];
                Some((areas.iter().map(|a| offset(whole, a)).collect(), rest.len()))
            });
        }
    }
}

//! The MPCBF subproblem in stage form, for the interior point ([`crate::ipm`]).
//!
//! The solver's state is `ξ_k = (x_k, u_{k−1})`: carrying the previous
//! input makes the rate penalty `(u_k − u_{k−1})ᵀS(u_k − u_{k−1})` a stage
//! cost. Stage `k` has, in this order:
//! - for `k ≥ 1`, the safe-set constraints at `x_k`: concave ones exactly
//!   (`−g_i(x_k) + margin ≤ 0`), the others by their tangent halfspace at
//!   the reference trajectory;
//! - for `k < N`, the polytopic input rows at `u_k`;
//! - with a tube (a declared disturbance), each of these tightened by its
//!   stage's amount (docs/robust.md);
//! - for `k = N`, the terminal constraint `(x_N − x̄_j)ᵀP_j(x_N − x̄_j) − 1 + margin ≤ 0`,
//!   unless the subproblem has no terminal set.

use crate::dense::dot;
use crate::ipm::{Duals, StageCost, Stages};
use crate::model::{Dims, Model, SafeKind};

mod fill;
pub use fill::Objective;

/// The length of the solver's state: `ξ = (x, u_{k−1})` when the cost has a
/// rate term, `x` alone when it has none (the previous input would only
/// carry a zero block through every product).
#[inline(always)]
pub const fn xi_len(d: Dims) -> usize {
    d.nx + if d.rate { d.nu } else { 0 }
}

/// The solver's problem shape for a model's subproblems: the state `ξ`
/// ([`xi_len`]), of which the dynamics act on the first `nx` entries.
#[inline(always)]
pub const fn shape(d: Dims) -> crate::ipm::Shape {
    crate::ipm::Shape {
        nx: xi_len(d),
        nu: d.nu,
        n: d.horizon,
        p: max_constraints(d),
        na: d.nx,
    }
}

/// No terminal constraint (best effort, or the horizon-only baseline).
pub const NO_SET: usize = usize::MAX;

/// The stage costs of one subproblem: three kinds of stage (the first, the
/// middle ones, the last) share their matrices; the linear terms are per
/// stage, because the filter's depend on the warm start and a reference
/// trajectory gives every stage its own target.
pub struct Costs<'a> {
    /// `Q` of stage 0, the middle stages and stage N (3 × nξ²).
    pub q: &'a mut [f64],
    /// `M` of stage 0 and the middle stages (2 × nξ·nu).
    pub m: &'a mut [f64],
    /// `R` of stage 0 and the others (2 × nu²).
    pub r: &'a mut [f64],
    /// `q_k` for every stage `0 … N` ((N + 1) × nξ).
    pub qv: &'a mut [f64],
    /// `r_k` for every stage (N × nu).
    pub rv: &'a mut [f64],
    /// The constant, counted at stage 0.
    pub constant: f64,
}

/// Which of the three kinds stage `k` of `n` is.
#[inline(always)]
fn kind(k: usize, n: usize) -> usize {
    if k == 0 {
        0
    } else if k < n {
        1
    } else {
        2
    }
}

impl Costs<'_> {
    /// The cost of stage `k`.
    #[inline(always)]
    pub fn stage(&self, k: usize, n: usize, nxi: usize, nu: usize) -> StageCost<'_> {
        let t = kind(k, n);
        let tm = t.min(1);
        // A block that is not there comes back empty, which the solver
        // rejects ([`crate::ipm`] checks every cost's lengths).
        fn block(a: &[f64], i: usize, len: usize) -> &[f64] {
            a.get(i * len..(i + 1) * len).unwrap_or(&[])
        }
        StageCost {
            q: block(&*self.q, t, nxi * nxi),
            m: block(&*self.m, tm, nxi * nu),
            r: block(&*self.r, tm, nu * nu),
            qv: block(&*self.qv, k, nxi),
            rv: if k < n { block(&*self.rv, k, nu) } else { &[] },
            constant: if k == 0 { self.constant } else { 0.0 },
        }
    }
}

/// Constraints per stage (see the module documentation).
#[inline(always)]
pub fn stage_count(d: Dims, k: usize, set: usize) -> usize {
    let mut m = 0;
    if k >= 1 {
        m += d.n_safe;
    }
    if k < d.horizon {
        m += d.n_rows;
    }
    if k == d.horizon && set != NO_SET {
        m += 1;
    }
    m
}

/// Where the constraints of stage `k` start in the solver's arrays.
#[inline(always)]
pub fn stage_offset(d: Dims, k: usize, set: usize) -> usize {
    (0..k).map(|l| stage_count(d, l, set)).sum()
}

/// How a safe-set constraint enters the subproblem, decided once when the
/// controller is built ([`classify`]). Stored as `f64` codes in the
/// controller's workspace.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Class {
    /// `g(x) = aᵀx + b` exactly (constant zero Hessian): kept exactly from
    /// stored `a`, `b`, without calling the model.
    Affine,
    /// Concave with a constant Hessian, which is stored.
    ConcaveConstant,
    /// Concave; value, gradient and Hessian come from the model.
    Concave,
    /// Convex or unknown: replaced by its tangent halfspace.
    Linearized,
}

impl Class {
    // Compared as floats: a float-to-integer cast saturates, which costs
    // several instructions on every constraint evaluation.
    #[inline(always)]
    fn from_code(v: f64) -> Class {
        if v == 0.0 {
            Class::Affine
        } else if v == 1.0 {
            Class::ConcaveConstant
        } else if v == 2.0 {
            Class::Concave
        } else {
            Class::Linearized
        }
    }

    fn code(self) -> f64 {
        self as u8 as f64
    }
}

/// Classifies every safe-set constraint and stores what the subproblems
/// reuse: the codes (n_safe), `a` (n_safe·nx), `b` (n_safe) of affine
/// constraints and the constant Hessians (n_safe·nx²). `x0` and `g` are
/// scratch (nx and n_safe long).
pub fn classify<M: Model>(
    model: &M,
    codes: &mut [f64],
    aff_a: &mut [f64],
    aff_b: &mut [f64],
    hess: &mut [f64],
    x0: &mut [f64],
    g: &mut [f64],
) {
    let d = model.dims();
    let nx = d.nx;
    x0.fill(0.0);
    model.safe_values(x0, g);
    for i in 0..d.n_safe {
        let h = &mut hess[i * nx * nx..(i + 1) * nx * nx];
        let class = if model.safe_kind(i) != SafeKind::Concave {
            Class::Linearized
        } else if model.safe_hessian_constant(i) {
            model.safe_hessian(i, x0, h);
            if h.iter().all(|v| *v == 0.0) {
                model.safe_gradient(i, x0, &mut aff_a[i * nx..(i + 1) * nx]);
                aff_b[i] = g[i];
                Class::Affine
            } else {
                Class::ConcaveConstant
            }
        } else {
            Class::Concave
        };
        codes[i] = class.code();
    }
}

/// Whether some safe-set constraint of these classes ([`classify`]) has a
/// Hessian: a concave one, kept exactly.
pub fn curved(codes: &[f64]) -> bool {
    codes.iter().any(|c| {
        matches!(
            Class::from_code(*c),
            Class::Concave | Class::ConcaveConstant
        )
    })
}

/// The most constraints a subproblem can have.
pub const fn max_constraints(d: Dims) -> usize {
    d.horizon * d.n_safe + d.horizon * d.n_rows + 1
}

/// One subproblem, borrowing the controller's data.
pub struct Subproblem<'a, M: Model> {
    /// The model.
    pub model: &'a M,
    /// Its dimensions.
    pub d: Dims,
    /// The terminal set, or [`NO_SET`].
    pub set: usize,
    /// The stage costs.
    pub costs: &'a Costs<'a>,
    /// Safe-set tightening.
    pub safe_margin: f64,
    /// Terminal tightening.
    pub terminal_margin: f64,
    /// Tangent halfspaces `a_kᵢᵀx + b_kᵢ ≤ 0` of the linearized
    /// constraints: `a` (N·n_safe·nx) and `b` (N·n_safe).
    pub lin_a: &'a [f64],
    /// See `lin_a`.
    pub lin_b: &'a [f64],
    /// With a tube: the tightening of every safe-set constraint at stages
    /// 1 … N (N·n_safe), added to each; empty without.
    pub tight: &'a [f64],
    /// With a tube: the tightening of every input row at stages 0 … N − 1
    /// (N·n_rows); empty without.
    pub row_tight: &'a [f64],
    /// The classes of the safe-set constraints and their stored data (see
    /// [`classify`]).
    pub class: &'a [f64],
    /// See `class`.
    pub aff_a: &'a [f64],
    /// See `class`.
    pub aff_b: &'a [f64],
    /// See `class`.
    pub hess_c: &'a [f64],
    /// Whether some safe-set constraint is concave, so has a Hessian
    /// ([`curved`]); without one, [`Stages::add_hessian`] skips the safe
    /// set.
    pub curved: bool,
    /// Scratch: safe-set values, a gradient, a Hessian and two vectors.
    pub g: &'a mut [f64],
    /// See `g`.
    pub grad: &'a mut [f64],
    /// See `g`.
    pub hess: &'a mut [f64],
    /// See `g`.
    pub t1: &'a mut [f64],
    /// See `g`.
    pub t2: &'a mut [f64],
}

impl<M: Model> Stages for Subproblem<'_, M> {
    // The model's own: the solver checks that the dynamics it is handed are
    // the model's (`ipm::kernels`).
    type Kernels = M::Kernels;

    #[inline(always)]
    fn shape(&self) -> crate::ipm::Shape {
        shape(self.model.dims())
    }

    #[inline(always)]
    fn cost(&self, k: usize) -> StageCost<'_> {
        let d = self.model.dims();
        self.costs.stage(k, d.horizon, xi_len(d), d.nu)
    }

    #[inline(always)]
    fn count(&self, k: usize) -> usize {
        stage_count(self.model.dims(), k, self.set)
    }

    /// Affine safe-set constraints, tangent halfspaces (fixed for a solve:
    /// the controller linearizes between solves) and the input rows.
    #[inline(always)]
    fn constant_row(&self, k: usize, i: usize) -> bool {
        let d = self.model.dims();
        let safe = if k >= 1 { d.n_safe } else { 0 };
        if i < safe {
            matches!(
                Class::from_code(self.class.get(i).copied().unwrap_or(f64::NAN)),
                Class::Affine | Class::Linearized
            )
        } else {
            k < d.horizon && i < safe + d.n_rows
        }
    }

    /// The terminal row, last of stage N, is
    /// `(x_N − x̄_j)ᵀP_j(x_N − x̄_j) − (1 − margin)`.
    #[inline(always)]
    fn ellipsoid_level(&self, k: usize, i: usize) -> Option<f64> {
        let terminal = k == self.model.dims().horizon && self.set != NO_SET;
        (terminal && i + 1 == self.count(k)).then_some(1.0 - self.terminal_margin)
    }

    #[inline(always)]
    fn eval(
        &mut self,
        k: usize,
        xi: &[f64],
        u: &[f64],
        c: &mut [f64],
        jac: &mut [f64],
        refresh: bool,
    ) {
        let d = self.model.dims();
        let (nx, nu) = (d.nx, d.nu);
        let (xi_n, nw) = (xi_len(d), xi_len(d) + nu);
        let Some(x) = xi.get(..nx) else {
            c.fill(f64::NAN);
            return;
        };
        // One value and one Jacobian row per constraint, in order; running
        // out of either (impossible: the solver sized them from `count`)
        // ends the evaluation instead of panicking.
        let mut rows = c.iter_mut().zip(jac.chunks_exact_mut(nw));
        if k >= 1 {
            let mut have_values = false;
            for i in 0..d.n_safe {
                let Some((ci, jr)) = rows.next() else {
                    return;
                };
                let tight = self
                    .tight
                    .get((k - 1) * d.n_safe + i)
                    .copied()
                    .unwrap_or(0.0);
                match Class::from_code(self.class.get(i).copied().unwrap_or(f64::NAN)) {
                    Class::Affine => {
                        let a = self.aff_a.get(i * nx..(i + 1) * nx).unwrap_or(&[]);
                        let b = self.aff_b.get(i).copied().unwrap_or(f64::NAN);
                        *ci = -(dot(a, x) + b) + self.safe_margin + tight;
                        if refresh {
                            jr.fill(0.0);
                            for (j, a) in jr.iter_mut().zip(a) {
                                *j = -a;
                            }
                        }
                    }
                    Class::Concave | Class::ConcaveConstant => {
                        if !have_values {
                            self.model.safe_values(x, self.g);
                            have_values = true;
                        }
                        self.model.safe_gradient(i, x, self.grad);
                        let g = self.g.get(i).copied().unwrap_or(f64::NAN);
                        *ci = -g + self.safe_margin + tight;
                        jr.fill(0.0);
                        for (j, g) in jr.iter_mut().zip(self.grad.iter().take(nx)) {
                            *j = -g;
                        }
                    }
                    Class::Linearized => {
                        let at = (k - 1) * d.n_safe + i;
                        let a = self.lin_a.get(at * nx..(at + 1) * nx).unwrap_or(&[]);
                        let b = self.lin_b.get(at).copied().unwrap_or(f64::NAN);
                        *ci = dot(a, x) + b + tight;
                        if refresh {
                            jr.fill(0.0);
                            for (j, a) in jr.iter_mut().zip(a) {
                                *j = *a;
                            }
                        }
                    }
                }
            }
        }
        if k < d.horizon {
            let (g, rhs) = (self.model.rows(), self.model.rows_rhs());
            for (r, (coeffs, rhs)) in g.chunks_exact(nu).zip(rhs).take(d.n_rows).enumerate() {
                let Some((ci, jr)) = rows.next() else {
                    return;
                };
                let tight = self.row_tight.get(k * d.n_rows + r).copied().unwrap_or(0.0);
                *ci = dot(coeffs, u) - rhs + tight;
                if refresh {
                    jr.fill(0.0);
                    for (j, a) in jr.iter_mut().skip(xi_n).zip(coeffs) {
                        *j = *a;
                    }
                }
            }
        }
        if k == d.horizon && self.set != NO_SET {
            let Some((ci, jr)) = rows.next() else {
                return;
            };
            let set = self.model.terminal(self.set);
            let (Some(t1), Some(t2), Some(center), Some(p)) = (
                self.t1.get_mut(..nx),
                self.t2.get_mut(..nx),
                set.center.get(..nx),
                set.p.get(..nx * nx),
            ) else {
                *ci = f64::NAN;
                return;
            };
            for ((t, x), c) in t1.iter_mut().zip(x).zip(center) {
                *t = x - c;
            }
            for (t, row) in t2.iter_mut().zip(p.chunks_exact(nx)) {
                *t = dot(row, t1);
            }
            *ci = dot(t1, t2) - 1.0 + self.terminal_margin;
            jr.fill(0.0);
            for (j, t) in jr.iter_mut().zip(t2.iter()) {
                *j = 2.0 * t;
            }
        }
    }

    #[inline(always)]
    fn add_hessian(&mut self, k: usize, xi: &[f64], w: &[f64], hxx: &mut [f64]) {
        let d = self.model.dims();
        let nx = d.nx;
        let nxi = xi_len(d);
        let (Some(x), Some(hxx)) = (xi.get(..nx), hxx.get_mut(..nxi * nxi)) else {
            return;
        };
        /// `hxx[a][b] += weight · h[a][b]` for an nx × nx `h` in the
        /// nxi × nxi `hxx` (both non-empty).
        #[inline(always)]
        fn add(hxx: &mut [f64], nxi: usize, weight: f64, h: &[f64], nx: usize) {
            // Row by row, not zipped (see `ipm::direction`).
            let mut rows = hxx.chunks_exact_mut(nxi);
            for h in h.chunks_exact(nx) {
                let Some(row) = rows.next() else {
                    return;
                };
                for (v, h) in row.iter_mut().zip(h) {
                    *v += weight * h;
                }
            }
        }
        if nx == 0 {
            return;
        }
        // The model's rows known at build time to be curved, written out
        // (`ipm::Kernels::add_curvature`), or the classes found at run time.
        if k >= 1
            && self.curved
            && !<M::Kernels as crate::ipm::Kernels>::add_curvature(
                w.get(..d.n_safe).unwrap_or(&[]),
                hxx,
            )
        {
            for (i, &wi) in w.iter().enumerate().take(d.n_safe) {
                if wi == 0.0 {
                    continue;
                }
                let code = self.class.get(i).copied().unwrap_or(f64::NAN);
                let h: &[f64] = match Class::from_code(code) {
                    Class::Affine | Class::Linearized => continue,
                    Class::ConcaveConstant => self
                        .hess_c
                        .get(i * nx * nx..(i + 1) * nx * nx)
                        .unwrap_or(&[]),
                    Class::Concave => {
                        self.model.safe_hessian(i, x, self.hess);
                        self.hess
                    }
                };
                // ∇²(−g) = −∇²g.
                add(hxx, nxi, -wi, h, nx);
            }
        }
        if k == d.horizon && self.set != NO_SET {
            let wt = w
                .get(stage_count(d, k, self.set).wrapping_sub(1))
                .copied()
                .unwrap_or(0.0);
            if wt != 0.0 {
                add(hxx, nxi, 2.0 * wt, self.model.terminal(self.set).p, nx);
            }
        }
    }
}

/// The plan's slacks and duals (`from`) shifted one stage earlier, like
/// the plan itself, into `to` (slacks, duals, bound duals): every
/// constraint takes the values of the same constraint one stage later, and
/// the last stage, which has no successor, keeps its own. The constraint
/// order is this module's (see the module docs and [`stage_offset`]).
#[inline(always)]
pub fn shift_duals(d: Dims, j: usize, from: Duals<'_>, to: (&mut [f64], &mut [f64], &mut [f64])) {
    let (n, nu) = (d.horizon, d.nu);
    let nv = n * nu;
    // Constraint `from` of the plan becomes constraint `to`; offsets
    // out of range (impossible: both have this set's layout) are skipped.
    let (ws, wz, wzb) = to;
    let (ps, pz, pzb) = (from.s, from.z, from.zb);
    let mut put = |to: usize, from: usize| {
        if let (Some(s), Some(z), Some(&s0), Some(&z0)) =
            (ws.get_mut(to), wz.get_mut(to), ps.get(from), pz.get(from))
        {
            *s = s0;
            *z = z0;
        }
    };
    for k in 0..=n {
        let to = stage_offset(d, k, j);
        // Safe-set constraints (stages 1 … N) come first in a stage.
        if k >= 1 {
            let from = stage_offset(d, (k + 1).min(n), j);
            for i in 0..d.n_safe {
                put(to + i, from + i);
            }
        }
        // Then the input rows (stages 0 … N−1), from the next stage
        // that has them.
        if k < n {
            let src = if k + 1 < n { k + 1 } else { k };
            let from = stage_offset(d, src, j) + if src >= 1 { d.n_safe } else { 0 };
            let to = to + if k >= 1 { d.n_safe } else { 0 };
            for r in 0..d.n_rows {
                put(to + r, from + r);
            }
        }
        // The terminal constraint stays where it is.
        if k == n {
            put(to + d.n_safe, to + d.n_safe);
        }
    }
    // Bounds: lower ones, then upper ones, stage-major.
    for block in [0, nv] {
        for i in 0..nv {
            let from = if i + nu < nv { i + nu } else { i };
            wzb[block + i] = pzb[block + from];
        }
    }
}

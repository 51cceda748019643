//! The worst case of one control step, for budgeting a control period on
//! a target before it is flown: how many subproblems and interior-point
//! iterations a step can take at most, and what one iteration costs in
//! floating-point operations.
//!
//! The bounds on solves and iterations are exact consequences of the step's
//! structure (docs/runtime.md, "Worst-case work"): every terminal set is
//! tried at most `scp_iters` rounds, the best-effort plan at most as many
//! more, and no solve runs past `max_iter`. The C API's step info (and the
//! lab's `Controller::last_work`) reports what a step really took, and
//! tests hold it to these bounds.
//!
//! The flop count is a model of the dense arithmetic of one iteration
//! (multiplications and additions both counted, divisions and square roots
//! as one each), taken term by term from the code in [`crate::ipm`]: the
//! rollout, the constraint evaluations (as affine rows; the model's own
//! polynomial evaluations come on top), the stage gradients, the adjoint
//! recursion, the Riccati factorization, two Newton directions
//! (predictor and corrector) and the infeasibility certificate's check,
//! which a stalled iteration makes (`ipm::farkas`). Zero blocks the solver skips (the augmented
//! state's) are not counted. Zero *entries* are, except where the code
//! skips them: in the safe-set gradients (the stage Hessian's rank-one
//! updates) and, from `SPARSE_FROM` dynamic states on, in `A` and `B` (the
//! Riccati products, `ipm/products.rs`); with the products written out for
//! the model (`ipm::Kernels`, `Nonzeros::written`) every product with `A`
//! and `B` counts their nonzeros alone (a unit entry is counted as a
//! multiplication though the kernel only adds it, so the count stays an
//! upper bound). [`budget_sparse`] takes those structural nonzeros
//! ([`Nonzeros`]); [`budget`] assumes them dense.
//! From 8 states on, rows with a single nonzero (state bounds) also cost
//! less than counted here; the count stays an upper bound.

use crate::controller::{REACH_ROUNDS, Settings};
use crate::ipm::{MASK_BITS, MAX_ACTIVE, SPARSE_FROM, WARM_ROUNDS};
use crate::model::Dims;
use crate::subproblem::{max_constraints, xi_len};

/// The structural nonzeros the solver's arithmetic depends on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Nonzeros {
    /// Of the safe-set gradients, over all `n_safe` rows (a box row has one).
    pub safe_gradients: usize,
    /// Of `A_d` (`nx × nx`; every entry for nonlinear dynamics, whose
    /// Jacobian changes).
    pub a: usize,
    /// Of `B_d` (`nx × nu`).
    pub b: usize,
    /// Whether the solver's products with `A_d` and `B_d` are written out
    /// for the model (`ipm::Kernels`, generated for affine dynamics): then
    /// the rollouts, the adjoint recursions and the Riccati products cost
    /// only the nonzeros at every size.
    pub written: bool,
}

impl Nonzeros {
    /// Every entry: the most any model of these dimensions can have.
    pub const fn dense(d: Dims) -> Self {
        Nonzeros {
            safe_gradients: d.n_safe * d.nx,
            a: d.nx * d.nx,
            b: d.nx * d.nu,
            written: false,
        }
    }
}

/// The worst case of one step of a controller with these dimensions and
/// settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Budget {
    /// Convex subproblems one step can solve at most.
    pub max_subproblems: usize,
    /// Interior-point iterations one step can take at most.
    pub max_iterations: usize,
    /// Floating-point operations of one interior-point iteration (the
    /// dense model above).
    pub flops_per_iteration: u64,
    /// Floating-point operations of one step's reachability tests at most
    /// ([`REACH_ROUNDS`] separating directions for every set).
    pub reach_flops: u64,
    /// Floating-point operations of the step's warm step at most
    /// ([`warm_flops`]; zero for nonlinear dynamics, which never try one).
    /// A refused warm step's work comes on top of the interior point's, so
    /// the worst case counts both.
    pub warm_flops: u64,
}

impl Budget {
    /// The worst case of one step: `max_iterations × flops_per_iteration`,
    /// the reachability tests and the warm step.
    pub const fn max_flops(&self) -> u64 {
        self.max_iterations as u64 * self.flops_per_iteration + self.reach_flops + self.warm_flops
    }
}

/// The worst case of one step ([`Budget`]), counting every entry as a
/// nonzero ([`Nonzeros::dense`]): the solver's arithmetic for any model of
/// these dimensions (the model's own evaluations come on top).
/// [`budget_sparse`] counts a model's own nonzeros.
pub const fn budget(d: Dims, s: &Settings) -> Budget {
    budget_sparse(d, s, Nonzeros::dense(d))
}

/// [`budget`] for a model with these structural nonzeros: the code skips
/// zero entries where the module documentation says, so they cost nothing.
pub const fn budget_sparse(d: Dims, s: &Settings, nz: Nonzeros) -> Budget {
    let rounds = if s.scp_iters == 0 { 1 } else { s.scp_iters };
    // Every set's rounds, then the best-effort plan's rounds when none
    // verified. This also bounds the lab's baselines: the horizon-only one
    // solves `2 · rounds` (n_sets ≥ 1) and skips no set, so it runs no
    // reachability test.
    let solves = d.n_sets * rounds + rounds;
    Budget {
        max_subproblems: solves,
        max_iterations: solves * s.solver.max_iter,
        flops_per_iteration: flops_per_iteration(d, nz),
        reach_flops: if d.nonlinear {
            0
        } else {
            d.n_sets as u64 * reach_flops(d)
        },
        warm_flops: if d.nonlinear { 0 } else { warm_flops(d) },
    }
}

/// Floating-point operations of one warm step at most (`ipm::warm_step`,
/// tried once per step, on the plan's set, dense): the Riccati factors of
/// the cost (when their key changed), the start's rollout and evaluation,
/// the unconstrained optimum, then [`WARM_ROUNDS`] rounds of
/// [`MAX_ACTIVE`] responses and the final solve, the Gram matrix and its
/// Cholesky, and the candidate's rollout, evaluation, gradients and
/// adjoint recursion for the convergence test.
pub const fn warm_flops(d: Dims) -> u64 {
    let n = xi_len(d) as u64;
    let m = d.nu as u64;
    let stages = d.horizon as u64;
    let p = max_constraints(d) as u64;
    let q = MAX_ACTIVE as u64;
    // Per stage: P·A, P·B, P·c, BᵀPB, BᵀPA, the Cholesky, the gains,
    // AᵀPA, R̃uxᵀK and the symmetrization.
    let factor =
        stages * (4 * n * n * n + 4 * n * n * m + 2 * n + 4 * m * m * n + m * m * m / 3 + n * n);
    // A backward pass (Bᵀt, the solve, Aᵀt + Kᵀr) and a forward pass.
    let sweep = stages * (4 * n * n + 8 * n * m + 2 * m * m + n);
    let evaluation = stages * 2 * (n * n + n * m) + p * 2 * (n + m);
    let gradients = stages * 2 * (n * n + n * m + m * m) + p * 2 * (n + m);
    let adjoint = stages * 2 * (n * m + n * n);
    let round = (q + 1) * sweep
        + q * q * 2 * (n + m)
        + q * q * q / 3
        + 2 * q * q
        + evaluation
        + gradients
        + adjoint;
    factor + evaluation + sweep + WARM_ROUNDS as u64 * round
}

/// Floating-point operations of one set's reachability test at most
/// (`controller::select`): `P` times the offset, then per direction two
/// products with `P`, two passes over `F_N` (`nx × N·nu`, dense) and the
/// vectors of the Frank–Wolfe step.
pub const fn reach_flops(d: Dims) -> u64 {
    let nx = d.nx as u64;
    let cols = (d.horizon * d.nu) as u64;
    let round = 4 * nx * nx + cols * (4 * nx + 3) + 16 * nx + 4;
    2 * nx * nx + 3 * nx + REACH_ROUNDS as u64 * round
}

/// Floating-point operations of one interior-point iteration (see the
/// module documentation for what is counted) for a model with these
/// structural nonzeros.
pub const fn flops_per_iteration(d: Dims, nz: Nonzeros) -> u64 {
    let n = xi_len(d) as u64; // the solver's state
    let na = d.nx as u64; // the part the dynamics act on
    let m = d.nu as u64;
    let stages = d.horizon as u64;
    let p = max_constraints(d) as u64;
    let nb = 2 * stages * m;
    // Per stage: x⁺ = A x + B u + c, over the nonzeros of A and B̄ (B and,
    // with a rate term, the identity that carries the input into ξ) when
    // written out.
    let (a_nz, bbar_nz) = (nz.a as u64, nz.b as u64 + if d.rate { m } else { 0 });
    let dynamics = if nz.written {
        2 * (a_nz + bbar_nz) + n
    } else {
        2 * (na * na + n * m) + n
    };
    // The rollout of the iterate, and the forward pass of each direction.
    let rollouts = 3 * stages * dynamics;
    // Constraint values and Jacobian rows (affine rows), and the stage
    // gradients: the cost's Q, M, R products plus Jᵀz.
    let constraints = p * 2 * na;
    let gradients = stages * 2 * (n * n + n * m + m * m) + p * 2 * (n + m);
    // Adjoint recursions: the dual residual's and each direction's (with
    // the gains' Kᵀρ term).
    let adjoint = if nz.written {
        stages * 2 * (bbar_nz + a_nz)
    } else {
        stages * 2 * (n * m + na * na)
    };
    let adjoints = 3 * adjoint + 2 * stages * 2 * n * m;
    // The Riccati factorization: the stage Hessian (a rank-one update per
    // constraint row, over its nonzeros: a safe-set row's lie in x, an
    // input row's in u, the terminal row is dense in x), P·A, P·B, R̃uu,
    // R̃ux, an m × m Cholesky, the gains, the next P and its symmetrization.
    let nnz = nz.safe_gradients as u64;
    let hessian =
        stages * nnz * 2 * (n + m) + stages * d.n_rows as u64 * 2 * m * m + 2 * na * (n + m);
    // P·A, P·B, BᵀPB, BᵀPA, AᵀPA: dense inner products, or sums over the
    // nonzero entries of A and of B̄ (B and, with a rate term, the identity
    // that carries the input into ξ).
    let xi = d.nx + if d.rate { d.nu } else { 0 };
    let masked = d.nx >= SPARSE_FROM && xi <= MASK_BITS && d.nu <= MASK_BITS;
    let products = if nz.written || masked {
        let (a, bbar) = (a_nz, bbar_nz);
        2 * n * a + 2 * n * bbar + 2 * m * bbar + 2 * na * bbar + 2 * na * a
    } else {
        2 * n * na * na + 2 * n * n * m + 2 * m * m * n + 2 * m * na * n + 2 * na * na * na
    };
    // The rest of a stage: the m × m Cholesky, the gains, R̃uxᵀK and the
    // symmetrization.
    let riccati_stage = products + (m * m * m) / 3 + m + 2 * m * m * n + 2 * n * n * m + n * n;
    let factor = hessian + stages * riccati_stage;
    // Each direction's affine terms (two triangular solves per stage) and
    // its slacks' and duals' steps; the step lengths and the update.
    let solves = 2 * stages * 2 * m * m;
    let steps = 2 * (p * (2 * (n + m) + 6) + nb * 6);
    let update = 4 * (p + nb) + stages * m * 2;
    // Reciprocals, residuals and the complementarity measure.
    let scalars = 8 * (p + nb);
    // The infeasibility certificate (`ipm::farkas`), at most once per
    // iteration: zᵀc and the ellipsoid's term, then Jᵀz, one more adjoint
    // recursion and the box's term.
    let certificate = 4 * p + p * 2 * (n + m) + adjoint + 4 * stages * m;
    rollouts
        + constraints
        + gradients
        + adjoints
        + factor
        + solves
        + steps
        + update
        + scalars
        + certificate
}

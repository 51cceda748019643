//! The interface between a controller and its model. Generated crates
//! implement it with compile-time constants and unrolled code; the CLI and
//! tests implement it with data built at run time from the problem model.
//!
//! Matrices are row-major slices. Everything here is read-only and cheap:
//! the controller calls it inside its step.

/// Dimensions of a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    /// States `n`.
    pub nx: usize,
    /// Inputs `m`.
    pub nu: usize,
    /// Horizon `N`.
    pub horizon: usize,
    /// Safe-set constraints.
    pub n_safe: usize,
    /// Polytopic input rows.
    pub n_rows: usize,
    /// Invariant sets (terminal sets) `C_j`.
    pub n_sets: usize,
    /// Whether the dynamics are nonlinear (polynomial): the subproblem then
    /// linearizes them at every stage of its reference with
    /// [`Model::jacobian`], in per-stage areas of the workspace. For a
    /// linear model `A_d`, `B_d` and `c_d` are used as they are.
    pub nonlinear: bool,
    /// Whether the cost has a rate term `Δuᵀ S Δu` (`S ≠ 0`). Only then
    /// does the solver's state carry the previous input, `ξ = (x, u_{k−1})`;
    /// without one it is `x` alone, which makes every Riccati product
    /// smaller (see [`crate::subproblem`]).
    pub rate: bool,
}

/// How the online problem treats a safe-set constraint `g(x) ≥ 0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafeKind {
    /// `g` is concave, so `{g ≥ 0}` is convex: the constraint is kept
    /// exactly, as the convex constraint `−g(x) ≤ 0`.
    Concave,
    /// `g` is convex (an obstacle): its tangent halfspace at a reference
    /// point is an inner approximation, `g(x) ≥ g(r) + ∇g(r)ᵀ(x − r) ≥ 0`.
    Convex,
    /// Neither is known: it is linearized too, which is not an inner
    /// approximation; plan verification decides.
    Other,
}

/// Cost data of the controller (paper eq. 9): stage cost
/// `(x − goal)ᵀQ(x − goal) + (u − u_goal)ᵀR(u − u_goal) + Δuᵀ S Δu` and
/// terminal cost `(x_N − goal)ᵀ P (x_N − goal)`.
#[derive(Debug, Clone, Copy)]
pub struct Cost<'a> {
    /// `Q`, n×n.
    pub q: &'a [f64],
    /// `R`, m×m.
    pub r: &'a [f64],
    /// `S`, m×m.
    pub s: &'a [f64],
    /// `P`, n×n.
    pub p: &'a [f64],
    /// The goal state.
    pub goal: &'a [f64],
    /// The goal's equilibrium input.
    pub goal_input: &'a [f64],
}

/// One terminal set `C_j = {x : 1 − (x − x̄)ᵀ P (x − x̄) ≥ 0}` with its local
/// law `u = ū + K (x − x̄)`, all from a verified certificate.
#[derive(Debug, Clone, Copy)]
pub struct TerminalSet<'a> {
    /// `x̄`.
    pub center: &'a [f64],
    /// `ū`.
    pub input: &'a [f64],
    /// `P = X⁻¹`, n×n.
    pub p: &'a [f64],
    /// `K`, m×n.
    pub k: &'a [f64],
}

/// The tube of a model with a bounded additive disturbance
/// `x⁺ = f(x, u) + w`, `|w_l| ≤ m_l` (docs/robust.md): the tightening that
/// makes every verified plan safe for every disturbance sequence. All
/// tables are computed and checked at build time.
#[derive(Debug, Clone, Copy)]
pub struct Tube<'a> {
    /// The tube gain `K_t`, m×n: the shifted plan corrects its inputs by
    /// `K_t` times the drift of its states.
    pub gain: &'a [f64],
    /// `ē_k`, the half-widths of stage `k`'s error box, for `k = 0 … N`
    /// ((N + 1) × n).
    pub state: &'a [f64],
    /// `κ_k` of every safe-set constraint, for `k = 0 … N`
    /// ((N + 1) × n_safe). Stage `k` checks
    /// `g(x) − Σ_l ē_{k,l} |∂_l g(x)| − κ_k ≥ 0`.
    pub safe: &'a [f64],
    /// `T_k` of every input bound, for `k = 0 … N − 1` (N × m): stage `k`'s
    /// input lies in `[lo + T_k, hi − T_k]`.
    pub inputs: &'a [f64],
    /// `T_k` of every polytopic input row, for `k = 0 … N − 1`
    /// (N × n_rows): stage `k` checks `G u + T_k ≤ w`.
    pub rows: &'a [f64],
}

/// No route: [`Routes::next`] of an island from which the goal's island
/// cannot be reached in the island graph.
pub const NO_ROUTE: usize = usize::MAX;

/// The island graph's routes toward the goal (docs/routing.md), computed at
/// build time on the exact model: for each terminal set `j`, the next set on
/// the cheapest route from `C_j` to the goal's set. A controller whose plan
/// ends in `C_j` steers its stage costs toward the center of `next[j]`
/// instead of the goal; the constraints of eq. 9 are unchanged, so routing
/// changes where the controller goes, never whether it is safe.
#[derive(Debug, Clone, Copy)]
pub struct Routes<'a> {
    /// The goal's island: the set whose center is nearest the goal (the
    /// goal's own set when the goal is a fixed point).
    pub goal: usize,
    /// Per set, the next set on its route: `goal` itself when the goal's set
    /// is reached directly (and for the goal's set), [`NO_ROUTE`] when the
    /// graph has no route.
    pub next: &'a [usize],
    /// The islands whose sets meet each set, as adjacency lists: set `j`'s
    /// are `neighbors[neighbor_start[j]..neighbor_start[j + 1]]`. The
    /// safety filter first tries its plan's set and these
    /// (docs/routing.md, "The filter"). Empty: every set, always.
    pub neighbors: &'a [usize],
    /// Where each set's targets start in `neighbors` (`n_sets + 1` entries).
    pub neighbor_start: &'a [usize],
    /// The data of the route follower that makes arrival a theorem
    /// (docs/routing.md, "Arrival"). `None`: routes without a proven bound.
    pub arrival: Option<Arrival<'a>>,
}

/// A goal the controller can be sent to while it runs
/// ([`crate::Controller::set_goal`]): an index into the model's goals,
/// `0 … Model::goals() − 1`. Goal 0 is the spec's `goal`, the one a
/// controller starts with; generated crates name each (`GOAL_EAST`, …).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Goal(pub usize);

/// What the controller reads of one goal: the state its stage costs track
/// in the goal's island, its equilibrium input, and the routes and arrival
/// bounds toward it (docs/routing.md, "Goals at run time"). The terminal
/// sets, the tube and verification do not depend on the goal, so neither
/// does safety.
#[derive(Debug, Clone, Copy)]
pub struct GoalData<'a> {
    /// The goal state.
    pub state: &'a [f64],
    /// Its equilibrium input.
    pub input: &'a [f64],
    /// The routes of the island graph toward this goal's island (`None`:
    /// the stage costs always track the goal).
    pub routes: Option<Routes<'a>>,
}

/// No proven bound: [`Arrival::bound`] of an island whose route has an
/// edge without a launch set or an island without a contraction rate.
pub const NO_BOUND: usize = usize::MAX;

/// What the route follower reads, all computed and checked at build time
/// on the exact model (docs/routing.md, "Arrival"). Per set `j` with a
/// bound, leading to `k = next[j]`:
/// - the launch set `L_j = {V_j(x − e_j) ≤ ε_j}` around the launch point
///   `e_j` (the first of the launch plan's states: `x̄_j`, or a point on
///   the way to the exit toward `C_k`), from every state of which the
///   launch plan below, corrected by `K_j`, was proven to verify into
///   `C_k`;
/// - `S_j`, the steps within which the follower takes every state of
///   `C_j` into `L_j`: `C_j`'s local law alone (by its contraction) when
///   `e_j = x̄_j`, else that law about a reference moved from `x̄_j` to
///   `e_j` in `H_j` hops, each taken once the state is within half the
///   reference's radius of it in `P_j`'s norm;
/// - `R_j`, the number of steps within which the follower reaches the
///   goal's island from anywhere in `C_j`: per island on the way a grace
///   of some horizons for the solver's plans, `S_j` law steps, and N.
#[derive(Debug, Clone, Copy)]
pub struct Arrival<'a> {
    /// Per set: `R_j` ([`NO_BOUND`]: none). For the goal's island `G + S_g`
    /// when its law brings every state into the goal's ball
    /// `{V_g ≤ ε_g}` (its `steer` and `launch`) within `S_g` steps, else `0`:
    /// the bounds then end at the goal's island.
    pub bound: &'a [usize],
    /// Per set: `k`, the island its launch plan leads to, the next on the
    /// follower's route (the fewest proven steps; it may differ from
    /// [`Routes::next`], the cheapest). [`NO_ROUTE`]: none.
    pub next: &'a [usize],
    /// Per set: `S_j`, the local law's steps from `V_j ≤ 1` into `L_j`
    /// (applied consecutively).
    pub steer: &'a [usize],
    /// Per set: `ε_j` (`0` without a launch set).
    pub launch: &'a [f64],
    /// Per set: the launch plan's inputs `u_0 … u_{N−1}` (N × m per set,
    /// zero without a launch set).
    pub inputs: &'a [f64],
    /// Per set: the launch plan's states `x_0 = e_j, …, x_N`
    /// ((N + 1) × n per set).
    pub states: &'a [f64],
    /// Per set: `H_j`, the hops of the approach to `e_j` (`0`: `e_j = x̄_j`,
    /// no approach).
    pub hops: &'a [usize],
    /// Per set: `r_j`, the approach's radius in `P_j`'s norm (`0`: none).
    pub radius: &'a [f64],
    /// Per set: `ū` at `e_j` (m per set).
    pub point_inputs: &'a [f64],
    /// The approaches' references `1 … H_j` (the last is `e_j`; the center
    /// is reference 0, with radius `r_j`): per reference its state (n), its
    /// equilibrium input (m) and its radius `ρ_i` (1) in `P_j`'s norm.
    /// For a linear model they are the segment's points
    /// `x̄_j + (i/H_j)(e_j − x̄_j)`, all of radius `r_j`; for a polynomial
    /// one, equilibria on the curved manifold. Set `j`'s are rows
    /// `ref_start[j] .. ref_start[j + 1]`, `H_j` of them.
    pub refs: &'a [f64],
    /// Per set and one more: where its rows of [`Arrival::refs`] start.
    pub ref_start: &'a [usize],
}

/// A discrete-time model, affine or polynomial, with polynomial safe-set
/// constraints, box and polytopic input constraints, and certified
/// terminal sets. For a polynomial model, `a`, `b` and `c` are its part of
/// degree ≤ 1 about the origin, [`Model::step`] is the whole map and
/// [`Model::jacobian`] its derivatives.
pub trait Model {
    /// The solver's products with `A_d` and `B_d` written out for this
    /// model ([`crate::ipm::Kernels`]; generated code emits them for affine
    /// dynamics), or [`crate::ipm::Generic`].
    type Kernels: crate::ipm::Kernels;
    /// The dimensions.
    fn dims(&self) -> Dims;
    /// `A_d`, n×n.
    fn a(&self) -> &[f64];
    /// `B_d`, n×m.
    fn b(&self) -> &[f64];
    /// `c_d`, n.
    fn c(&self) -> &[f64];
    /// `x⁺ = A_d x + B_d u + c_d`. Generated code overrides it with an
    /// unrolled version; the default reads the matrices.
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        step_affine(self, x, u, out);
    }
    /// `∂f/∂x` (n×n) and `∂f/∂u` (n×m) of the discrete-time map at
    /// `(x, u)`, row-major. Only called when [`Dims::nonlinear`]; the
    /// default is the linear model's `A_d` and `B_d`.
    fn jacobian(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) {
        let _ = (x, u);
        for (o, v) in a.iter_mut().zip(self.a()) {
            *o = *v;
        }
        for (o, v) in b.iter_mut().zip(self.b()) {
            *o = *v;
        }
    }
    /// The local law of terminal set `j` at `x`. The default is the linear
    /// law `ū + K (x − x̄)`; a model whose certificate holds a polynomial
    /// law overrides it.
    fn local_law(&self, j: usize, x: &[f64], u: &mut [f64]) {
        backup_input(&self.terminal(j), x, u);
    }
    /// Lower input bounds.
    fn u_lower(&self) -> &[f64];
    /// Upper input bounds.
    fn u_upper(&self) -> &[f64];
    /// Polytopic rows `G u ≤ w`: `G`, n_rows×m.
    fn rows(&self) -> &[f64];
    /// Their right-hand sides `w`.
    fn rows_rhs(&self) -> &[f64];
    /// How constraint `i` is convexified.
    fn safe_kind(&self, i: usize) -> SafeKind;
    /// `g_i(x)` for every safe-set constraint.
    fn safe_values(&self, x: &[f64], g: &mut [f64]);
    /// `∇g_i(x)`.
    fn safe_gradient(&self, i: usize, x: &[f64], grad: &mut [f64]);
    /// `∇²g_i(x)`, n×n (needed for `SafeKind::Concave`).
    fn safe_hessian(&self, i: usize, x: &[f64], hess: &mut [f64]);
    /// Whether `∇²g_i` is constant (degree ≤ 2), so it is evaluated once per
    /// Newton matrix instead of once per predicted state. Default: `false`.
    fn safe_hessian_constant(&self, i: usize) -> bool {
        let _ = i;
        false
    }
    /// Terminal set `j`.
    fn terminal(&self, j: usize) -> TerminalSet<'_>;
    /// `h_j(x) = 1 − (x − x̄_j)ᵀ P_j (x − x̄_j)`, the CBF of set `j`.
    /// Generated code overrides it with an unrolled version.
    fn h(&self, j: usize, x: &[f64]) -> f64 {
        h(&self.terminal(j), x)
    }
    /// `∇h_j(x) = −2 P_j (x − x̄_j)`.
    fn h_gradient(&self, j: usize, x: &[f64], out: &mut [f64]) {
        let set = self.terminal(j);
        let n = set.center.len();
        for i in 0..n {
            let mut row = 0.0;
            for k in 0..n {
                row += set.p[i * n + k] * (x[k] - set.center[k]);
            }
            out[i] = -2.0 * row;
        }
    }
    /// The cost data.
    fn cost(&self) -> Cost<'_>;
    /// The tube of a model with a declared disturbance. Default: none, and
    /// the controller's guarantee is for the exact model.
    fn tube(&self) -> Option<Tube<'_>> {
        None
    }
    /// The routes of the island graph. Default: none, and the stage costs
    /// always track the goal.
    fn routes(&self) -> Option<Routes<'_>> {
        None
    }
    /// How many goals the controller may be switched between at run time
    /// ([`Goal`]). Default 1: the spec's goal alone.
    fn goals(&self) -> usize {
        1
    }
    /// Goal `g`'s target and routes; `None` for `g ≥ goals()`. Default:
    /// goal 0 is [`Cost::goal`] with [`Model::routes`]. A model with
    /// several goals overrides it (and keeps goal 0 the same as the
    /// default's).
    fn goal(&self, g: usize) -> Option<GoalData<'_>> {
        (g == 0).then(|| {
            let cost = self.cost();
            GoalData {
                state: cost.goal,
                input: cost.goal_input,
                routes: self.routes(),
            }
        })
    }
}

/// `x⁺ = A_d x + B_d u + c_d` from a model's matrices: the default of
/// [`Model::step`], for implementations that override it for other models.
#[inline(always)]
pub fn step_affine<M: Model + ?Sized>(model: &M, x: &[f64], u: &[f64], out: &mut [f64]) {
    let d = model.dims();
    let (a, b, c) = (model.a(), model.b(), model.c());
    for i in 0..d.nx {
        let mut v = c[i];
        for j in 0..d.nx {
            v += a[i * d.nx + j] * x[j];
        }
        for j in 0..d.nu {
            v += b[i * d.nu + j] * u[j];
        }
        out[i] = v;
    }
}

/// `h_j(x) = 1 − (x − x̄)ᵀ P (x − x̄)`.
pub fn h(set: &TerminalSet<'_>, x: &[f64]) -> f64 {
    let n = set.center.len();
    let mut acc = 0.0;
    for i in 0..n {
        let di = x[i] - set.center[i];
        let mut row = 0.0;
        for k in 0..n {
            row += set.p[i * n + k] * (x[k] - set.center[k]);
        }
        acc += di * row;
    }
    1.0 - acc
}

/// The local law `ū + K (x − x̄)` of a terminal set.
#[inline(always)]
pub fn backup_input(set: &TerminalSet<'_>, x: &[f64], u: &mut [f64]) {
    // Zipped rather than indexed: `local_law` is not always inlined, and
    // without the set's constant lengths in view the optimizer would keep a
    // bounds check (and a panic) on the step path (tests/panic-check).
    let n = set.center.len();
    for (i, (u, v0)) in u.iter_mut().zip(set.input).enumerate() {
        let row = set.k.get(i * n..(i + 1) * n).unwrap_or(&[]);
        let mut v = *v0;
        for ((k, x), c) in row.iter().zip(x).zip(set.center) {
            v += k * (x - c);
        }
        *u = v;
    }
}

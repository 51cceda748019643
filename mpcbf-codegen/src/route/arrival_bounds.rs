//! The route follower's bounds and tables (docs/routing.md, "Arrival"):
//! per island the steps within which the follower reaches the goal's
//! island, summed along edges with a launch set ([`crate::route::launch`]) from
//! the law's steps and the approaches' counts, and those data flattened as
//! [`mpcbf_runtime::Arrival`] reads them.
//!
//! Assumes: the graph's edges with their launch levels and plans (the
//! `route` pass). Guarantees: every bound is a sum of proven counts, and
//! an island's printed bound is the largest over the islands that meet it,
//! so it holds from every state of the island.

use nalgebra::{DMatrix, DVector};

use mpcbf_runtime::NO_ROUTE;

use crate::lower::Lowered;
use crate::route::graph::{EdgePlan, GRACE_HORIZONS, Graph, IslandArrival};
use crate::route::launch::law_steps;

/// The route follower's data per island. First along the cost routes the
/// stage costs follow (`graph.next`), wherever every edge on the way has a
/// launch set from its center; then, for the other islands, the fewest
/// proven steps over
/// any edges with a launch set (Dijkstra from the islands already bound,
/// ties to the lower index). Edge `j → k` takes `S_j + N` steps, `S_j` the
/// law's steps from `V_j ≤ 1` to its level by `C_j`'s contraction
/// certificate (or the approach's steps to a launch point other than the
/// center, [`crate::route::graph::Approach::steps`]), after a grace of
/// [`GRACE_HORIZONS`] `· N` steps:
/// `R_goal = G + S_goal` ([`goal_arrival`]; `0` when the goal's law has
/// no count into the goal's ball), `R_j = G + S_j + N + R_k`. Following the cost
/// route where it can is what keeps the follower out of the way: a plan
/// into the route's next island always leaves a witness within budget.
pub fn arrival(
    l: &Lowered,
    graph: &Graph,
    plans: &[((usize, usize), EdgePlan)],
) -> Vec<IslandArrival> {
    let s = l.sets.len();
    let n = l.dims.horizon;
    let mut out: Vec<IslandArrival> = (0..s).map(|j| unbound(j == graph.goal)).collect();
    if let Some(a) = goal_arrival(l, graph.goal) {
        out[graph.goal] = a;
    }
    // Edge j → k as the follower's: its level, S_j and the bound through k.
    let through =
        |out: &[IslandArrival], j: usize, k: usize, center: bool| -> Option<IslandArrival> {
            let e = graph.edges.iter().find(|e| (e.from, e.to) == (j, k))?;
            let eps = e.launch?;
            let plan = plans
                .iter()
                .find(|(e, _)| *e == (j, k))
                .map(|(_, p)| p.clone())?;
            if center && plan.approach.is_some() {
                return None;
            }
            let steer = match &plan.approach {
                Some(a) => a.steps(),
                None => law_steps(l, j, eps)?,
            };
            let bound = (GRACE_HORIZONS * n)
                .checked_add(steer)?
                .checked_add(n)?
                .checked_add(out[k].bound?)?;
            Some(IslandArrival {
                next: Some(k),
                launch: Some(eps),
                steer: Some(steer),
                approach: plan.approach.clone(),
                bound: Some(bound),
                reach: None,
                plan: Some(plan),
            })
        };
    // Along the cost routes, from the goal outward (at most s hops), over
    // edges launched from a center: an approach's count is far looser than
    // the law's, and where the cost routes need one the fewest steps over
    // every edge below are the better bound.
    for _ in 0..s {
        for j in 0..s {
            let k = graph.next[j];
            if j != graph.goal
                && out[j].bound.is_none()
                && k != NO_ROUTE
                && let Some(a) = through(&out, j, k, true)
            {
                out[j] = a;
            }
        }
    }
    let fixed: Vec<bool> = out.iter().map(|a| a.bound.is_some()).collect();
    let mut done = vec![false; s];
    while let Some(v) = (0..s)
        .filter(|&v| !done[v] && out[v].bound.is_some())
        .min_by_key(|&v| (out[v].bound, v))
    {
        done[v] = true;
        for e in graph.edges.iter().filter(|e| e.to == v && !done[e.from]) {
            let j = e.from;
            if !fixed[j]
                && let Some(a) = through(&out, j, v, false)
                && out[j].bound.is_none_or(|b| a.bound.is_some_and(|c| c < b))
            {
                out[j] = a;
            }
        }
    }
    // The follower runs only where another island has a bound
    // (`Tables::of`); without one the goal's leg would be a bound nothing
    // follows, so the goal's island keeps its plain 0.
    if !(0..s).any(|j| j != graph.goal && out[j].bound.is_some()) {
        out[graph.goal] = unbound(true);
    }
    // The printed bound: a state in several islands starts the follower
    // with the largest of their bounds (the most room for the solver's
    // plans), so an island's own bound holds for all of it only as the
    // largest over the islands that meet it.
    let reach: Vec<Option<usize>> = (0..s)
        .map(|j| {
            let own = out[j].bound?;
            Some(
                (0..s)
                    .filter(|&i| i != j && intersect(l, i, j))
                    .filter_map(|i| out[i].bound)
                    .fold(own, usize::max),
            )
        })
        .collect();
    for (a, r) in out.iter_mut().zip(reach) {
        a.reach = r;
    }
    out
}

/// An island before the search: no bound, or `0` for the goal's.
fn unbound(goal: bool) -> IslandArrival {
    IslandArrival {
        next: None,
        launch: None,
        steer: None,
        approach: None,
        bound: goal.then_some(0),
        reach: goal.then_some(0),
        plan: None,
    }
}

/// The goal's own island as the last leg of every route: from anywhere in
/// `C_g` its law brings the state into `{V_g ≤ ε_g}` within `S_g` steps
/// ([`law_steps`]), `ε_g` the largest level inside the ball of the spec's
/// goal tolerance `τ` about the goal, `τ² λ_min(P_g)` (rounded down by a
/// relative 10⁻⁹: `V_g(δ) ≥ λ_min(P_g)‖δ‖²`, so `V_g ≤ ε_g` gives
/// `‖δ‖ ≤ τ`). Its bound is `G + S_g`: the goal is then one more island
/// whose launch set is the ball, and arriving is launching from it.
/// `None` when the goal's island lies inside the ball already (`ε_g ≥ 1`:
/// entering it is arriving), or the law has no count to that level (no
/// contraction certificate, or `ε_g` below its floor): the bounds then end
/// at the goal's island, as before.
pub fn goal_arrival(l: &Lowered, goal: usize) -> Option<IslandArrival> {
    let set = l.sets.get(goal)?;
    let nx = l.dims.nx;
    let low = crate::certify::linalg::min_eig(&DMatrix::from_row_slice(nx, nx, &set.p));
    let tol = l.goal_tolerance;
    let eps = tol * tol * low * (1.0 - 1e-9);
    if !(eps > 0.0 && eps < 1.0) {
        return None;
    }
    let steer = law_steps(l, goal, eps)?;
    let bound = (GRACE_HORIZONS * l.dims.horizon).checked_add(steer)?;
    Some(IslandArrival {
        next: None,
        launch: Some(eps),
        steer: Some(steer),
        approach: None,
        bound: Some(bound),
        // Set with every island's once the bounds are known (`arrival`).
        reach: None,
        plan: None,
    })
}

/// Whether ellipsoids `C_i` and `C_j` may meet: they are disjoint exactly
/// when some `λ ∈ (0, 1)` has
/// `f(λ) = λ(1 − λ) dᵀ P_i (λ P_i + (1 − λ) P_j)⁻¹ P_j d > 1`, `d = x̄_i − x̄_j`
/// (the least of `λ V_i + (1 − λ) V_j` exceeds 1). `f` is concave, so a
/// grid and a golden-section refinement find its maximum; missing it only
/// reports a meeting that is not, which loosens a bound, never breaks it.
pub fn intersect(l: &Lowered, i: usize, j: usize) -> bool {
    let nx = l.dims.nx;
    let (a, b) = (&l.sets[i], &l.sets[j]);
    let pi = DMatrix::from_row_slice(nx, nx, &a.p);
    let pj = DMatrix::from_row_slice(nx, nx, &b.p);
    let d = DVector::from_iterator(nx, a.center.iter().zip(&b.center).map(|(x, y)| x - y));
    let f = |lam: f64| -> f64 {
        let m = &pi * lam + &pj * (1.0 - lam);
        match m.cholesky() {
            Some(c) => lam * (1.0 - lam) * (&pi * &d).dot(&c.solve(&(&pj * &d))),
            None => 0.0,
        }
    };
    let grid = 64;
    let best =
        (1..grid).max_by(|&x, &y| f(x as f64 / grid as f64).total_cmp(&f(y as f64 / grid as f64)));
    let Some(k) = best else { return true };
    let (mut lo, mut hi) = ((k - 1) as f64 / grid as f64, (k + 1) as f64 / grid as f64);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..40 {
        let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if f(x1) < f(x2) {
            lo = x1;
        } else {
            hi = x2;
        }
    }
    !(f(0.5 * (lo + hi)) > 1.0)
}

/// The follower's data flattened as [`mpcbf_runtime::Arrival`] reads it,
/// for the interpreted model and emitted code alike.
#[derive(Debug, Clone, PartialEq)]
pub struct Tables {
    /// `R_j` ([`mpcbf_runtime::NO_BOUND`]: none).
    pub bound: Vec<usize>,
    /// The island each launch plan leads to ([`NO_ROUTE`]: none).
    pub next: Vec<usize>,
    /// `S_j` (`0` without a bound).
    pub steer: Vec<usize>,
    /// `ε_j` (`0` without a launch set).
    pub launch: Vec<f64>,
    /// The launch plans' inputs, `N × m` per set.
    pub inputs: Vec<f64>,
    /// The launch plans' states, `(N + 1) × n` per set: the first is the
    /// launch point.
    pub states: Vec<f64>,
    /// The approach's hops `H` to the launch point (`0`: the launch point
    /// is the center).
    pub hops: Vec<usize>,
    /// The approach's radius `r` (`0` without one).
    pub radius: Vec<f64>,
    /// The launch points' equilibrium inputs, `m` per set.
    pub point_inputs: Vec<f64>,
    /// The approaches' references, state, input and radius per row
    /// ([`crate::route::graph::Approach::refs`]).
    pub refs: Vec<f64>,
    /// Per set and one more: its first row in `refs`.
    pub ref_start: Vec<usize>,
}

impl Tables {
    /// The tables of a graph's arrival data; `None` when no island but the
    /// goal's has a bound (then the follower has nothing to do).
    pub fn of(l: &Lowered, graph: &Graph) -> Option<Tables> {
        let d = l.dims;
        let bounded =
            |j: usize| j != graph.goal && graph.arrival.get(j).is_some_and(|a| a.bound.is_some());
        if !(0..l.sets.len()).any(bounded) {
            return None;
        }
        let mut t = Tables {
            bound: Vec::new(),
            next: Vec::new(),
            steer: Vec::new(),
            launch: Vec::new(),
            inputs: Vec::new(),
            states: Vec::new(),
            hops: Vec::new(),
            radius: Vec::new(),
            point_inputs: Vec::new(),
            refs: Vec::new(),
            ref_start: vec![0],
        };
        for (j, a) in graph.arrival.iter().enumerate() {
            t.bound.push(a.bound.unwrap_or(mpcbf_runtime::NO_BOUND));
            let plan = a
                .plan
                .as_ref()
                .filter(|_| a.bound.is_some() && j != graph.goal);
            t.next
                .push(a.next.filter(|_| plan.is_some()).unwrap_or(NO_ROUTE));
            // The goal's island launches into its ball (`goal_arrival`):
            // its steps and level, without a plan or a next island.
            let leg = plan.is_some() || (j == graph.goal && a.launch.is_some());
            t.steer.push(if leg { a.steer.unwrap_or(0) } else { 0 });
            t.launch.push(if leg { a.launch.unwrap_or(0.0) } else { 0.0 });
            let approach = plan.and_then(|p| p.approach.as_ref());
            t.hops.push(approach.map_or(0, |a| a.hops));
            t.radius.push(approach.map_or(0.0, |a| a.radius));
            if let Some(a) = approach {
                t.refs.extend(&a.refs);
            }
            t.ref_start.push(t.refs.len() / (d.nx + d.nu + 1));
            match plan {
                Some(p) => {
                    t.inputs.extend(&p.inputs);
                    t.states.extend(&p.states);
                    t.point_inputs.extend(&p.point_input);
                }
                None => {
                    t.inputs.extend(std::iter::repeat_n(0.0, d.horizon * d.nu));
                    t.states
                        .extend(l.sets[j].center.iter().cycle().take((d.horizon + 1) * d.nx));
                    t.point_inputs.extend(&l.sets[j].input);
                }
            }
        }
        Some(t)
    }

    /// The runtime's view of the tables.
    pub fn view(&self) -> mpcbf_runtime::Arrival<'_> {
        mpcbf_runtime::Arrival {
            bound: &self.bound,
            next: &self.next,
            steer: &self.steer,
            launch: &self.launch,
            inputs: &self.inputs,
            states: &self.states,
            hops: &self.hops,
            radius: &self.radius,
            point_inputs: &self.point_inputs,
            refs: &self.refs,
            ref_start: &self.ref_start,
        }
    }
}

impl Tables {
    /// The bytes these tables take as generated constants (`usize` and
    /// `f64` are 8 bytes on the targets mpcbf supports).
    pub fn bytes(&self) -> usize {
        8 * (self.bound.len()
            + self.next.len()
            + self.steer.len()
            + self.launch.len()
            + self.inputs.len()
            + self.states.len()
            + self.hops.len()
            + self.radius.len()
            + self.point_inputs.len()
            + self.refs.len()
            + self.ref_start.len())
    }
}

impl Graph {
    /// The bytes of goal `g`'s tables in generated code: its route table
    /// and goal island, its state and input, and the route follower's
    /// tables ([`crate::route::arrival_bounds::Tables`]). The edges and the
    /// neighbourhoods are shared by every goal and not counted.
    pub fn goal_table_bytes(&self, l: &Lowered, g: usize) -> usize {
        let Some(graph) = self.goal_graph(g) else {
            return 0;
        };
        let tables = Tables::of(l, graph).map_or(0, |t| t.bytes());
        8 * (graph.next.len() + 1 + l.dims.nx + l.dims.nu) + tables
    }
}

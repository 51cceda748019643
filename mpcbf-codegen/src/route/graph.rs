//! The island graph of a spec's verified terminal sets and the routes over
//! it toward the goal (docs/routing.md): the data the `route` pass
//! ([`crate::route`]) builds, and the pure functions of it (goal island,
//! exit points, cheapest routes).
//!
//! An edge `j → k` says the controller can pass from island `C_j` into
//! `C_k`. It is decided with the runtime's own controller on the exact
//! model (`Controller::route_probe`), never with a solver's tolerance: a
//! plan ending in `C_k`, its stage costs tracking `C_k`'s center, with no
//! previous plan or input, must pass the runtime's verification
//! - **from the center** `x̄_j` (an edge of kind [`EdgeKind::Center`]), or
//! - **from the exit point**: where the segment from `x̄_j` toward `x̄_k`
//!   leaves `C_j`, pulled in by [`EXIT_SHRINK`] ([`EdgeKind::Exit`]). A
//!   controller whose plans end in `C_j` while its costs pull toward
//!   `x̄_k` drives the state there. When the two sets overlap on that
//!   segment, the exit point lies in both, and `C_k`'s own law shows that
//!   a plan into `C_k` exists, so such islands are connected.
//!
//! The edge's cost is the verified plan's eq. 9 cost.
//!
//! Routes are cheapest paths to the goal's island by edge cost, except that
//! an island with an edge straight into the goal's island goes there
//! directly: routing never detours a controller that could already plan
//! into the goal's set. Everything here is deterministic: a pure function
//! of the lowered data.

use mpcbf_runtime::NO_ROUTE;

use crate::lower::Lowered;

/// The exit point is this fraction of the way from `x̄_j` to where the
/// segment toward `x̄_k` leaves `C_j`, so it lies strictly inside.
pub const EXIT_SHRINK: f64 = 0.98;

/// How an edge was established.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeKind {
    /// A verified plan from the source's center ends in the target set.
    Center,
    /// A verified plan from the source's exit point toward the target's
    /// center ends in the target set.
    Exit,
}

/// One edge of the island graph.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Edge {
    /// The source island (set index).
    pub from: usize,
    /// The target island.
    pub to: usize,
    /// The verified plan's eq. 9 cost, tracking the target's center.
    pub cost: f64,
    /// How the edge was established.
    pub kind: EdgeKind,
    /// `ε_jk`, the level of the edge's launch set `{V_j(x − e) ≤ ε_jk}`
    /// around its launch point `e` (the center `x̄_j`, or for an edge from
    /// the exit point a point on the way there), from every state of which
    /// its launch plan, corrected by `K_j`, was proven to verify
    /// ([`crate::route::launch`]; with a disturbance, against the tube's
    /// tightened checks); `None`: no level passed, or (exit edges) no
    /// approach to the point was proven ([`crate::route::approach`]).
    pub launch: Option<f64>,
}

/// An edge's launch plan from its launch point (`x̄_j`, or a point on the
/// way to the exit point): inputs `N × m`, states `(N + 1) × n`.
#[derive(Debug, Clone, PartialEq)]
pub struct EdgePlan {
    /// `ū_0 … ū_{N−1}`.
    pub inputs: Vec<f64>,
    /// `x̄_0 = e, …, x̄_N`: `e` is the launch point.
    pub states: Vec<f64>,
    /// The launch point's equilibrium input (`ū_j` at the center).
    pub point_input: Vec<f64>,
    /// How the follower gets from `C_j` to a launch point other than the
    /// center ([`crate::route::approach`]); `None` from the center, where `C_j`'s
    /// law alone does.
    pub approach: Option<Approach>,
}

/// A launch point on the segment toward the next island, with its
/// equilibrium input.
#[derive(Debug, Clone, PartialEq)]
pub struct LaunchPoint {
    /// `e`.
    pub point: Vec<f64>,
    /// `ū_e`, with `A e + B ū_e + c = e`.
    pub input: Vec<f64>,
}

/// The proven approach from anywhere in `C_j` to a launch set around `e`
/// ([`crate::route::approach`], [`crate::route::approach_polynomial`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Approach {
    /// `r_0`: the error radius about the center, in `P_j`'s norm; for
    /// linear dynamics every reference's.
    pub radius: f64,
    /// `H`: the hops from `x̄_j` to `e`.
    pub hops: usize,
    /// `S`: `C_j`'s law steps from anywhere in `C_j` to `‖x − x̄_j‖ ≤ r_0/2`.
    pub settle: usize,
    /// `T`: the most law steps that halve the error after a hop.
    pub wait: usize,
    /// `Σ T_i` over the hops but the last: the steps from the first hop to
    /// the last (`(H − 1) T` for linear dynamics).
    pub travel: usize,
    /// The references `r_1 … r_H` (`r_H = e`), each its state, its
    /// equilibrium input and its radius `ρ_i`: for linear dynamics the
    /// segment's points `x̄_j + (i/H)(e − x̄_j)`, all of radius `r_0`; for
    /// polynomial dynamics equilibria on a curve ([`crate::route::approach_polynomial`]).
    #[serde(skip)]
    pub refs: Vec<f64>,
}

impl Approach {
    /// Steps from anywhere in `C_j` into the launch set: `S + Σ T_i`.
    pub fn steps(&self) -> usize {
        self.settle.saturating_add(self.travel)
    }
}

/// The steps each island grants the solver's plans before the follower
/// asks for contraction, in horizons: part of every bound, so that a
/// controller on time is rarely overridden. Over 500 sampled starts
/// (`mpcbf-codegen/tests/arrival.rs`), 4, 8, 12 and 24 horizons left 325,
/// 220, 184 and 36 follower steps on the maze, whose slowest arrival took
/// 95, 100, 92 and 90 steps against 83 without the follower; at 12 one
/// start of its region-of-attraction map still arrived after the map's
/// 150-step cut, at 24 none.
pub const GRACE_HORIZONS: usize = 24;

/// What the route follower knows of one island (docs/routing.md,
/// "Arrival"), along its route.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct IslandArrival {
    /// The island the launch plan leads to: the next on the follower's
    /// route, the fewest proven steps to the goal's island.
    pub next: Option<usize>,
    /// `ε_j`: the launch level of the edge to that island.
    pub launch: Option<f64>,
    /// `S_j`: the steps the local law needs from anywhere in `C_j` into the
    /// launch set ([`crate::route::launch::law_steps`]), or the approach's
    /// ([`Approach::steps`]) when the launch point is not the center.
    pub steer: Option<usize>,
    /// The approach to a launch point other than the center, when the
    /// edge's plan starts there (`None`: from the center).
    pub approach: Option<Approach>,
    /// `R_j`: the steps within which the follower reaches the goal's
    /// island from anywhere in `C_j` on the nominal model, summed along
    /// its route (`G + S + N` per edge, `G` the grace of
    /// [`GRACE_HORIZONS`]; `0` for the goal's island). `None`: no
    /// way to the goal's island over edges with a launch set and islands
    /// with a contraction rate.
    pub bound: Option<usize>,
    /// The bound the theorem gives for every state of `C_j`: the largest
    /// `R_i` over the islands that meet `C_j` (itself included), since a
    /// state in several starts the follower with the largest of theirs.
    /// This is the number `synth` prints.
    pub reach: Option<usize>,
    /// The edge's plan from `x̄_j` that the launch set was proven for.
    #[serde(skip)]
    pub plan: Option<EdgePlan>,
}

/// The island graph and its routes toward the goal.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Graph {
    /// The goal's island: the set of the goal's fixed point, or else the
    /// set whose center is nearest the goal in the stage weight `Q`.
    pub goal: usize,
    /// Every edge, ordered by source then target.
    pub edges: Vec<Edge>,
    /// Per island, the next island on its route ([`NO_ROUTE`]: none);
    /// the goal's island points to itself.
    pub next: Vec<usize>,
    /// Per island, the summed edge cost of its route (infinite: none).
    #[serde(serialize_with = "finite_or_null")]
    pub cost_to_go: Vec<f64>,
    /// Per island, the islands whose sets meet it (`crate::route::arrival_bounds::intersect`),
    /// in index order: the safety filter's neighbourhoods.
    pub meets: Vec<Vec<usize>>,
    /// Per island, the route follower's data and arrival bound
    /// (`crate::route::arrival_bounds::arrival`; empty until it is computed).
    pub arrival: Vec<IslandArrival>,
    /// The further goals a controller may be sent to at run time
    /// (`mpc.goals` after the spec's `goal`), in order, each with its
    /// fixed point's name and its graph: the same edges and meets, its own
    /// routes and arrival bounds. Empty (and absent in the JSON) for a
    /// spec with one goal.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub goals: Vec<(String, Graph)>,
}

fn finite_or_null<S: serde::Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeSeq;
    let mut seq = s.serialize_seq(Some(v.len()))?;
    for x in v {
        seq.serialize_element(&x.is_finite().then_some(*x))?;
    }
    seq.end()
}

impl Graph {
    /// Goal `g`'s graph (`0`: this one, the spec's goal), as the runtime's
    /// `Goal(g)` selects it.
    pub fn goal_graph(&self, g: usize) -> Option<&Graph> {
        match g {
            0 => Some(self),
            g => self.goals.get(g - 1).map(|(_, graph)| graph),
        }
    }

    /// How many goals the controller may be sent to.
    pub fn goal_count(&self) -> usize {
        1 + self.goals.len()
    }

    /// The islands from which the goal's island cannot be reached.
    pub fn unrouted(&self) -> impl Iterator<Item = usize> + '_ {
        self.next
            .iter()
            .enumerate()
            .filter(|(_, n)| **n == NO_ROUTE)
            .map(|(j, _)| j)
    }

    /// What a build should say about the graph: one warning that names
    /// every island from which no route leads to the goal's (none of their
    /// edges reaches an island with a route, or they would have one), with
    /// the advice that holds for all of them at once.
    pub fn warnings(&self, l: &Lowered) -> Vec<String> {
        let name = |j: usize| format!("`{}`", l.fixed_point(j));
        let cut: Vec<usize> = self.unrouted().collect();
        if cut.is_empty() {
            return Vec::new();
        }
        const SHOWN: usize = 12;
        let mut names: Vec<String> = cut.iter().take(SHOWN).map(|&j| name(j)).collect();
        if cut.len() > SHOWN {
            names.push(format!("and {} more", cut.len() - SHOWN));
        }
        vec![format!(
            "no route to the goal's island {} from {} of {} islands ({}): no verified plan leads from them to an island with a route, and a controller whose plans end there tracks the goal directly and may stall. If the safe set separates them from the goal (a wall, or a gap no plan of N steps crosses), no fixed point can connect them; otherwise fixed points between them and the goal's island{} can{}",
            name(self.goal),
            cut.len(),
            self.next.len(),
            names.join(", "),
            horizon_lever(l.dims.horizon).0,
            horizon_lever(l.dims.horizon).1
        )]
    }

    /// The route follower's arrival bound of every island, one line each,
    /// for reports and generated docs: `R` steps from anywhere in the
    /// island to within the goal tolerance of the goal (the goal's island
    /// first, when its law has a count into that ball; else to the goal's
    /// island), and what they are made of.
    pub fn arrival_lines(&self, l: &Lowered) -> Vec<String> {
        let n = l.dims.horizon;
        let name = |j: usize| l.fixed_point(j);
        let goal = self.arrival.get(self.goal).and_then(|a| {
            let (reach, b, steer, eps) = (a.reach?, a.bound?, a.steer?, a.launch?);
            let leg = format!(
                "{} of grace, {steer} law steps into V ≤ {} about its center",
                GRACE_HORIZONS * n,
                crate::display::num(eps)
            );
            let tol = crate::display::num(l.goal_tolerance);
            Some(if reach == b {
                format!("`{}`, the goal's: within {b} steps to within {tol} of the goal ({leg})", name(self.goal))
            } else {
                format!(
                    "`{}`, the goal's: within {reach} steps to within {tol} of the goal, the largest bound of the islands it meets (its own {b}: {leg})",
                    name(self.goal)
                )
            })
        });
        let others = (0..self.next.len())
            .filter(|&j| j != self.goal)
            .map(|j| {
                let a = self.arrival.get(j);
                match a.and_then(|a| Some((a.reach?, a.bound?, a.steer?, a.launch?, a.next?))) {
                    Some((reach, b, steer, eps, k)) => {
                        let steering = match a.and_then(|a| a.approach.as_ref()) {
                            Some(ap) => format!(
                                "{steer} law steps toward a launch point on the way out ({} hops) into V ≤ {} about it",
                                ap.hops,
                                crate::display::num(eps)
                            ),
                            None => format!("{steer} law steps into V ≤ {}", crate::display::num(eps)),
                        };
                        let route = format!(
                            "{} of grace, {steering}, {n} to `{}`, then its bound",
                            GRACE_HORIZONS * n,
                            name(k)
                        );
                        if reach == b {
                            format!("`{}`: within {b} steps ({route})", name(j))
                        } else {
                            format!(
                                "`{}`: within {reach} steps, the largest bound of the islands it meets (its own {b}: {route})",
                                name(j)
                            )
                        }
                    }
                    None => format!("`{}`: no bound ({})", name(j), self.unbound_reason(l, j)),
                }
            });
        goal.into_iter().chain(others).collect()
    }

    /// Why island `j` has no arrival bound, with what would give one: the
    /// first edge on its cost route without a launch set, or no route.
    pub fn unbound_reason(&self, l: &Lowered, j: usize) -> String {
        let name = |j: usize| l.fixed_point(j);
        let route = self.route(j);
        if route.last() != Some(&self.goal) {
            return "no route to the goal's island".to_string();
        }
        let edge = route.windows(2).find_map(|w| {
            let e = self.edges.iter().find(|e| (e.from, e.to) == (w[0], w[1]))?;
            e.launch.is_none().then_some(e)
        });
        let Some(e) = edge else {
            return "no way to the goal's island over edges with a launch set".to_string();
        };
        let (a, b) = (name(e.from), name(e.to));
        let why = match e.kind {
            EdgeKind::Center => format!(
                "its plans from `{a}`'s center, corrected by `{a}`'s law, leave no room for an error"
            ),
            EdgeKind::Exit => format!(
                "no plan from a point on the way to `{a}`'s exit point leaves room for an approach to it"
            ),
        };
        format!(
            "the edge `{a}` → `{b}` on its route has no launch set: {why}; a fixed point between `{a}` and `{b}`{} would give one{}",
            horizon_lever(l.dims.horizon).0,
            horizon_lever(l.dims.horizon).1
        )
    }

    /// The islands that meet each island ([`Graph::meets`]) as adjacency
    /// lists, as [`mpcbf_runtime::Routes`] reads them: every neighbour in
    /// island order, and where each island's start (`n_sets + 1` offsets).
    pub fn adjacency(&self) -> (Vec<usize>, Vec<usize>) {
        let mut targets = Vec::new();
        let mut start = Vec::with_capacity(self.meets.len() + 1);
        for m in &self.meets {
            start.push(targets.len());
            targets.extend(m);
        }
        start.push(targets.len());
        (targets, start)
    }

    /// The route from island `j`: `j`, then each next island up to the
    /// goal's (just `j` when it has none).
    pub fn route(&self, j: usize) -> Vec<usize> {
        let mut out = vec![j];
        let mut at = j;
        while at != self.goal {
            match self.next.get(at) {
                Some(&n) if n != NO_ROUTE && !out.contains(&n) => {
                    out.push(n);
                    at = n;
                }
                _ => break,
            }
        }
        out
    }
}

/// The goal's island of lowered data (see [`Graph::goal`]).
pub fn goal_island(l: &Lowered, goal_fixed_point: Option<&str>) -> usize {
    if let Some(name) = goal_fixed_point
        && let Some(j) = l.sets.iter().position(|s| s.fixed_point == name)
    {
        return j;
    }
    let nx = l.dims.nx;
    let dist = |c: &[f64]| {
        let e: Vec<f64> = c.iter().zip(&l.cost.goal).map(|(a, b)| a - b).collect();
        (0..nx)
            .map(|i| e[i] * (0..nx).map(|k| l.cost.q[i * nx + k] * e[k]).sum::<f64>())
            .sum::<f64>()
    };
    (0..l.sets.len())
        .min_by(|&a, &b| dist(&l.sets[a].center).total_cmp(&dist(&l.sets[b].center)))
        .unwrap_or(0)
}

/// Where the segment from `x̄_j` to `x̄_k` leaves `C_j`, pulled in by
/// [`EXIT_SHRINK`] (`x̄_k` itself, pulled in, when it lies inside):
/// `x̄_j + t (x̄_k − x̄_j)` with `t` from [`exit_fraction`].
pub fn exit_point(l: &Lowered, j: usize, k: usize) -> Vec<f64> {
    let (a, b) = (&l.sets[j].center, &l.sets[k].center);
    let t = exit_fraction(l, j, k);
    a.iter().zip(b).map(|(a, b)| a + t * (b - a)).collect()
}

/// The exit point's fraction of the way from `x̄_j` to `x̄_k`: with
/// `d = x̄_k − x̄_j` the boundary is at `1/√(dᵀ P_j d)`, pulled in by
/// [`EXIT_SHRINK`] (and at most 1).
pub fn exit_fraction(l: &Lowered, j: usize, k: usize) -> f64 {
    let (a, b) = (&l.sets[j].center, &l.sets[k].center);
    let p = &l.sets[j].p;
    let n = a.len();
    let d: Vec<f64> = a.iter().zip(b).map(|(a, b)| b - a).collect();
    let dpd: f64 = (0..n)
        .map(|i| d[i] * (0..n).map(|m| p[i * n + m] * d[m]).sum::<f64>())
        .sum();
    EXIT_SHRINK * if dpd > 1.0 { 1.0 / dpd.sqrt() } else { 1.0 }
}

/// Significant digits of the edge costs the routes compare. Symmetric
/// islands have costs that differ only by the solver's last digits (the
/// double integrator's four: 53.527908243615 against …265); rounding makes
/// those ties, which go to the lower index, so routes do not hang on
/// rounding.
pub const ROUTE_DIGITS: i32 = 6;

/// `x` rounded to [`ROUTE_DIGITS`] significant digits.
fn rounded(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(ROUTE_DIGITS - 1 - libm::log10(x.abs()).floor() as i32);
    (x * scale).round() / scale
}

/// Cheapest routes to `goal` over `edges` (Dijkstra from the goal on the
/// reversed graph, on costs rounded to [`ROUTE_DIGITS`]; ties go to the
/// lower index, so the result is deterministic), with direct edges into
/// the goal's island preferred.
pub fn routes(goal: usize, s: usize, edges: Vec<Edge>) -> Graph {
    let mut cost = vec![f64::INFINITY; s];
    let mut next = vec![NO_ROUTE; s];
    let mut done = vec![false; s];
    if goal < s {
        cost[goal] = 0.0;
        next[goal] = goal;
    }
    while let Some(v) = (0..s)
        .filter(|&v| !done[v] && cost[v].is_finite())
        .min_by(|&a, &b| cost[a].total_cmp(&cost[b]).then(a.cmp(&b)))
    {
        done[v] = true;
        for e in edges.iter().filter(|e| e.to == v && !done[e.from]) {
            let c = cost[v] + rounded(e.cost);
            if c < cost[e.from] {
                cost[e.from] = c;
                next[e.from] = v;
            }
        }
    }
    for e in edges.iter().filter(|e| e.to == goal) {
        next[e.from] = goal;
        cost[e.from] = rounded(e.cost);
    }
    Graph {
        goal,
        edges,
        next,
        cost_to_go: cost,
        meets: Vec::new(),
        arrival: Vec::new(),
        goals: Vec::new(),
    }
}

/// Horizons from which the advice stops suggesting a longer one.
pub const LONG_HORIZON: usize = 100;

/// The horizon's part of the advice when islands lack routes or launch
/// sets, as a clause inside the advice and one after it. A longer horizon
/// lets a plan reach further, but past [`LONG_HORIZON`] stages it mostly
/// makes every probe a larger program (and the tube, with a disturbance,
/// wider): there the advice points the other way, so that it never pushes
/// further in the direction that just failed (a spec with N = 500 found no
/// edges where N = 20 found six).
pub fn horizon_lever(n: usize) -> (String, String) {
    if n < LONG_HORIZON {
        (", or a longer horizon,".to_string(), String::new())
    } else {
        (
            String::new(),
            format!(
                "; the horizon, N = {n}, is already long: a longer one will not help, and a shorter one (N = 20 to 50) often finds plans a long one misses"
            ),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Below LONG_HORIZON the advice offers a longer horizon; from it on it
    /// never does, and offers a shorter one instead.
    #[test]
    fn the_horizon_advice_never_points_past_a_long_horizon() {
        for n in [1, 20, LONG_HORIZON - 1] {
            let (inline, after) = horizon_lever(n);
            assert_eq!(inline, ", or a longer horizon,");
            assert!(after.is_empty());
        }
        for n in [LONG_HORIZON, 500] {
            let (inline, after) = horizon_lever(n);
            assert!(inline.is_empty());
            assert!(!after.contains("a longer horizon,"), "{after}");
            assert!(
                after.contains(&format!("N = {n}")) && after.contains("a shorter one"),
                "{after}"
            );
        }
    }
}

//! Pass `route`: the island graph of a lowered spec, decided by the
//! runtime's own controller on the exact model (docs/routing.md).
//!
//! Assumes: `Lowered` from [`crate::lower`] (so from a verified
//! certificate). Guarantees: every edge `j → k` of the returned graph is a
//! plan into `C_k` that the runtime verified from `C_j`'s center or exit
//! point ([`crate::route::graph`]) with a finite eq. 9 cost, and the routes are
//! the cheapest paths over those edges; an edge's launch level, when it
//! has one, passed [`crate::route::launch`]'s check, and every island's arrival
//! bound is summed from those levels and the verified contraction rates.
//! The result is a pure function of the lowered data. This is the one pass
//! that runs closed-loop probes, once per compile.

pub mod approach;
pub mod approach_polynomial;
pub mod arrival_bounds;
pub mod graph;
pub mod launch;

use mpcbf_runtime::{Controller, Model, Settings, workspace_len};

use crate::interp::Interpreted;
use crate::lower::Lowered;
use crate::route::approach::launch_points;
use crate::route::arrival_bounds::{arrival, intersect};
use crate::route::graph::{
    Edge, EdgeKind, EdgePlan, Graph, LaunchPoint, exit_point, goal_island, routes,
};
use crate::route::launch::{law_steps, level};

/// How much of each input's half range the launch plans leave free, tried
/// in order (the largest launch level wins): a plan that rides an input
/// bound, as most plans from a center do, has no room for the correction
/// `K_j e` that the launch set needs.
pub const LAUNCH_INPUT_ROOM: [f64; 3] = [0.05, 0.2, 0.5];

/// How much of the target set's level the launch plans leave free, tried
/// in order for the edges that got no launch set without: a plan that ends
/// on the target's boundary, as a plan from too far for N steps does, has
/// no room for the error of a launch set.
pub const TARGET_ROOM: [f64; 2] = [0.0, 0.3];

/// Builds the island graph of lowered data: for every ordered pair of
/// islands, a route probe from the source's center, else from its exit
/// point; then, for every edge, its launch plan and level
/// ([`crate::route::launch`], with an approach to the launch point for an edge
/// from an exit point, [`crate::route::approach`]) and the follower's arrival
/// bounds. The probes'
/// model has no routes of its own.
///
/// `others` are the further goals a controller may be sent to at run time
/// (`mpc.goals` after the first): each gets its own routes and arrival
/// bounds over the same edges ([`Graph::goals`]), and then every edge gets
/// a launch plan, the goal's island's too.
pub fn build(l: &Lowered, goal_fixed_point: Option<&str>, others: &[String]) -> Graph {
    let s = l.sets.len();
    let goal = goal_island(l, goal_fixed_point);
    let model = Interpreted::new(l.clone(), None);
    let mut buf = vec![0.0; workspace_len(model.dims())];
    let mut edges = Vec::new();
    let Ok(mut c) = Controller::new(model, &mut buf, Settings::default()) else {
        return routes(goal, s, edges);
    };
    // A plan can verify although its solve ended without an objective (a
    // numerical failure leaves it infinite); an edge needs a finite
    // verified cost, for the routes to compare and for emitted code.
    let mut probe = |x: &[f64], k: usize| c.route_probe(x, k).filter(|cost| cost.is_finite());
    for j in 0..s {
        for k in (0..s).filter(|&k| k != j) {
            let (cost, kind) = match probe(&l.sets[j].center, k) {
                Some(cost) => (Some(cost), EdgeKind::Center),
                None => (probe(&exit_point(l, j, k), k), EdgeKind::Exit),
            };
            if let Some(cost) = cost {
                edges.push(Edge {
                    from: j,
                    to: k,
                    cost,
                    kind,
                    launch: None,
                });
            }
        }
    }
    let mut graph = routes(goal, s, edges);
    let skip = others.is_empty().then_some(goal);
    let plans = launch_plans(l, &mut graph, skip);
    graph.meets = (0..s)
        .map(|j| (0..s).filter(|&i| i != j && intersect(l, i, j)).collect())
        .collect();
    graph.arrival = arrival(l, &graph, &plans);
    graph.goals = others
        .iter()
        .map(|name| {
            let mut g = routes(goal_island(l, Some(name)), s, graph.edges.clone());
            g.meets = graph.meets.clone();
            g.arrival = arrival(l, &g, &plans);
            (name.clone(), g)
        })
        .collect();
    graph
}

/// The launch plan and level of every edge but those from `skip` (the
/// goal's island, when it is the only goal): from a center,
/// probes from the center; from an exit point, probes from each launch
/// point on the way there ([`crate::route::approach::launch_points`]), kept only
/// with a proven approach. Each probe runs on the model with each
/// [`LAUNCH_INPUT_ROOM`] taken off the input box (and, for the edges still
/// without a launch set, [`TARGET_ROOM`] off the target set) and is checked
/// on the real one. The fewest steps into the launch set win (ties to the
/// first): from the center that is the highest level. Stores the level on
/// the edge.
fn launch_plans(
    l: &Lowered,
    graph: &mut Graph,
    skip: Option<usize>,
) -> Vec<((usize, usize), EdgePlan)> {
    let d = l.dims;
    // Every edge's launch points: its center, or the points on its way out.
    let route: Vec<((usize, usize), Vec<LaunchPoint>)> = graph
        .edges
        .iter()
        .filter(|e| Some(e.from) != skip)
        .map(|e| {
            let points = match e.kind {
                EdgeKind::Center => vec![LaunchPoint {
                    point: l.sets[e.from].center.clone(),
                    input: l.sets[e.from].input.clone(),
                }],
                EdgeKind::Exit if l.map.is_some() => {
                    approach_polynomial::launch_points(l, e.from, e.to)
                }
                EdgeKind::Exit => launch_points(l, e.from, e.to),
            };
            ((e.from, e.to), points)
        })
        .filter(|(_, points)| !points.is_empty())
        .collect();
    let mut best: Vec<Option<(usize, f64, EdgePlan)>> = vec![None; route.len()];
    let rooms = TARGET_ROOM
        .iter()
        .flat_map(|&t| LAUNCH_INPUT_ROOM.iter().map(move |&u| (t, u)));
    for (target, room) in rooms {
        let mut tight = l.clone();
        for (lo, hi) in tight.u_lower.iter_mut().zip(tight.u_upper.iter_mut()) {
            let half = 0.5 * (*hi - *lo);
            *lo += room * half;
            *hi -= room * half;
        }
        // The target's level 1 − t: `P / (1 − t)`.
        for set in &mut tight.sets {
            for v in &mut set.p {
                *v /= 1.0 - target;
            }
        }
        let model = Interpreted::new(tight, None);
        let mut buf = vec![0.0; workspace_len(model.dims())];
        let Ok(mut c) = Controller::new(model, &mut buf, Settings::default()) else {
            continue;
        };
        let mut inputs = vec![0.0; d.horizon * d.nu];
        let mut states = vec![0.0; (d.horizon + 1) * d.nx];
        for (slot, ((j, k), points)) in best.iter_mut().zip(&route) {
            let (j, k) = (*j, *k);
            // Room in the target only where the plans into all of it had
            // no launch set.
            if target > 0.0 && slot.is_some() {
                continue;
            }
            for e in points {
                inputs.fill(f64::NAN);
                let ok = c
                    .route_plan(&e.point, k, &mut inputs, &mut states)
                    .is_some();
                if !ok || !inputs.iter().all(|v| v.is_finite()) {
                    continue;
                }
                let mut plan = EdgePlan {
                    inputs: inputs.clone(),
                    states: states.clone(),
                    point_input: e.input.clone(),
                    approach: None,
                };
                let Some(eps) = level(l, j, k, &plan) else {
                    continue;
                };
                // From the center a level without a law count (no
                // contraction rate) is still the edge's level.
                let steps = if e.point == l.sets[j].center {
                    Some(law_steps(l, j, eps).unwrap_or(usize::MAX))
                } else {
                    plan.approach = if l.map.is_some() {
                        approach_polynomial::approach(l, j, e, eps)
                    } else {
                        approach::approach(l, j, e, eps)
                    };
                    plan.approach.as_ref().map(|a| a.steps())
                };
                if let Some(steps) = steps
                    && slot
                        .as_ref()
                        .is_none_or(|(b, b_eps, _)| steps < *b || (steps == *b && eps > *b_eps))
                {
                    *slot = Some((steps, eps, plan));
                }
            }
        }
    }
    let mut out = Vec::new();
    for (found, ((j, k), _)) in best.into_iter().zip(route) {
        if let Some((_, eps, plan)) = found {
            if let Some(e) = graph.edges.iter_mut().find(|e| (e.from, e.to) == (j, k)) {
                e.launch = Some(eps);
            }
            out.push(((j, k), plan));
        }
    }
    out
}

//! Pass `route`: the island graph of a lowered spec, decided by the
//! runtime's own controller on the exact model (docs/routing.md).
//!
//! Assumes: `Lowered` from [`crate::lower`] (so from a verified
//! certificate). Guarantees: every edge `j → k` of the returned graph is a
//! plan into `C_k` that the runtime verified from `C_j`'s center or exit
//! point ([`crate::graph`]) with a finite eq. 9 cost, and the routes are
//! the cheapest paths over those edges; an edge's launch level, when it
//! has one, passed [`crate::launch`]'s check, and every island's arrival
//! bound is summed from those levels and the verified contraction rates.
//! The result is a pure function of the lowered data. This is the one pass
//! that runs closed-loop probes, once per compile.

use mpcbf_runtime::{Controller, Model, Settings, workspace_len};

use crate::graph::{Edge, EdgeKind, EdgePlan, Graph, exit_point, goal_island, routes};
use crate::interp::Interpreted;
use crate::launch::{arrival, intersect, level};
use crate::lower::Lowered;

/// How much of each input's half range the launch plans leave free, tried
/// in order (the largest launch level wins): a plan that rides an input
/// bound, as most plans from a center do, has no room for the correction
/// `K_j e` that the launch set needs.
pub const LAUNCH_INPUT_ROOM: [f64; 3] = [0.05, 0.2, 0.5];

/// Builds the island graph of lowered data: for every ordered pair of
/// islands, a route probe from the source's center, else from its exit
/// point; then, for every edge from a center, its launch plan and
/// level ([`crate::launch`]) and the follower's arrival bounds. The probes'
/// model has no routes of its own.
pub fn build(l: &Lowered, goal_fixed_point: Option<&str>) -> Graph {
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
    let plans = launch_plans(l, &mut graph);
    graph.meets = (0..s)
        .map(|j| (0..s).filter(|&i| i != j && intersect(l, i, j)).collect())
        .collect();
    graph.arrival = arrival(l, &graph, &plans);
    graph
}

/// The launch plan and level of every edge from a center: probes
/// from the center on the model with each [`LAUNCH_INPUT_ROOM`] taken off
/// the input box, each checked on the real one; the highest level wins
/// (ties to the first). Stores the level on the edge.
fn launch_plans(l: &Lowered, graph: &mut Graph) -> Vec<((usize, usize), EdgePlan)> {
    let d = l.dims;
    let route: Vec<(usize, usize)> = graph
        .edges
        .iter()
        .filter(|e| e.kind == EdgeKind::Center && e.from != graph.goal)
        .map(|e| (e.from, e.to))
        .collect();
    let mut best: Vec<Option<(f64, EdgePlan)>> = vec![None; route.len()];
    for room in LAUNCH_INPUT_ROOM {
        let mut tight = l.clone();
        for (lo, hi) in tight.u_lower.iter_mut().zip(tight.u_upper.iter_mut()) {
            let half = 0.5 * (*hi - *lo);
            *lo += room * half;
            *hi -= room * half;
        }
        let model = Interpreted::new(tight, None);
        let mut buf = vec![0.0; workspace_len(model.dims())];
        let Ok(mut c) = Controller::new(model, &mut buf, Settings::default()) else {
            continue;
        };
        let mut inputs = vec![0.0; d.horizon * d.nu];
        let mut states = vec![0.0; (d.horizon + 1) * d.nx];
        for (slot, &(j, k)) in best.iter_mut().zip(&route) {
            inputs.fill(f64::NAN);
            let ok = c
                .route_plan(&l.sets[j].center, k, &mut inputs, &mut states)
                .is_some();
            if !ok || !inputs.iter().all(|v| v.is_finite()) {
                continue;
            }
            let plan = EdgePlan {
                inputs: inputs.clone(),
                states: states.clone(),
            };
            if let Some(eps) = level(l, j, k, &plan)
                && slot.as_ref().is_none_or(|(b, _)| eps > *b)
            {
                *slot = Some((eps, plan));
            }
        }
    }
    let mut out = Vec::new();
    for (found, (j, k)) in best.into_iter().zip(route) {
        if let Some((eps, plan)) = found {
            if let Some(e) = graph.edges.iter_mut().find(|e| (e.from, e.to) == (j, k)) {
                e.launch = Some(eps);
            }
            out.push(((j, k), plan));
        }
    }
    out
}

//! Pass `route`: the island graph of a lowered spec, decided by the
//! runtime's own controller on the exact model (docs/routing.md).
//!
//! Assumes: `Lowered` from [`crate::lower`] (so from a verified
//! certificate). Guarantees: every edge `j → k` of the returned graph is a
//! plan into `C_k` that the runtime verified from `C_j`'s center or exit
//! point ([`crate::graph`]) with a finite eq. 9 cost, and the routes are
//! the cheapest paths over
//! those edges; the result is a pure function of the lowered data. This is
//! the one pass that runs closed-loop probes, once per compile.

use mpcbf_runtime::{Controller, Model, Settings, workspace_len};

use crate::graph::{Edge, EdgeKind, Graph, exit_point, goal_island, routes};
use crate::interp::Interpreted;
use crate::lower::Lowered;

/// Builds the island graph of lowered data: for every ordered pair of
/// islands, a route probe from the source's center, else from its exit
/// point. The probes' model has no routes of its own.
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
                });
            }
        }
    }
    routes(goal, s, edges)
}

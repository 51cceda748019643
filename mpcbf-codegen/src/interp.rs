//! The interpreted model: the runtime's `Model` over the lowered data of a
//! spec ([`crate::lower`]) and its island graph, for the `route` pass's
//! probes at build time and for the CLI, simulations and tests (through
//! `mpcbf-sim`). Generated
//! crates implement the same trait with constants emitted from the same
//! lowered data; equivalence tests hold the two together.

use crate::lower::Lowered;
use crate::route::arrival_bounds::Tables;
use crate::route::graph::Graph;
use mpcbf_runtime::{Cost, Dims, GoalData, Model, SafeKind, TerminalSet};

/// A `Model` backed by heap data.
#[derive(Debug, Clone)]
pub struct Interpreted {
    dims: Dims,
    lowered: Lowered,
    /// The island graph [`Model::routes`] serves (`None`: no routes, as for
    /// the `route` pass's own probes).
    graph: Option<Graph>,
    /// The route follower's tables of `graph` ([`crate::route::arrival_bounds::Tables`]).
    arrival: Option<Tables>,
    /// The same for each further goal of `graph` ([`Graph::goals`]).
    goal_arrival: Vec<Option<Tables>>,
    /// `graph`'s adjacency lists ([`Graph::adjacency`]).
    adjacency: (Vec<usize>, Vec<usize>),
    /// What [`Model::terminal`] answers for an index out of range, as
    /// generated code does: NaN of the right sizes, which every check
    /// rejects (center, input, `P`, `K`).
    no_set: [Vec<f64>; 4],
}

impl Interpreted {
    /// The model of lowered data, routed over `graph` if given. Front doors
    /// take it from [`crate::Compiled::model`].
    pub fn new(lowered: Lowered, graph: Option<Graph>) -> Self {
        let Dims { nx, nu, .. } = lowered.dims;
        let nan = |len: usize| vec![f64::NAN; len];
        let arrival = graph.as_ref().and_then(|g| Tables::of(&lowered, g));
        let goal_arrival = graph
            .iter()
            .flat_map(|g| &g.goals)
            .map(|(_, g)| Tables::of(&lowered, g))
            .collect();
        let adjacency = graph.as_ref().map(Graph::adjacency).unwrap_or_default();
        Interpreted {
            arrival,
            goal_arrival,
            adjacency,
            dims: lowered.dims,
            no_set: [nan(nx), nan(nu), nan(nx * nx), nan(nu * nx)],
            lowered,
            graph,
        }
    }

    /// The same model planning over another horizon (the baselines of
    /// `mpcbf-sim`).
    pub fn with_horizon(mut self, horizon: usize) -> Self {
        self.dims.horizon = horizon;
        self
    }
}

/// Variable `i` of a map over `(x, u)`, states first.
fn xu(x: &[f64], u: &[f64], nx: usize, i: usize) -> f64 {
    let v = if i < nx { x.get(i) } else { u.get(i - nx) };
    v.copied().unwrap_or(f64::NAN)
}

impl Model for Interpreted {
    // The reference: the solver's generic products.
    type Kernels = mpcbf_runtime::ipm::Generic;
    fn dims(&self) -> Dims {
        self.dims
    }
    fn a(&self) -> &[f64] {
        &self.lowered.a_d
    }
    fn b(&self) -> &[f64] {
        &self.lowered.b_d
    }
    fn c(&self) -> &[f64] {
        &self.lowered.c_d
    }
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        let Some(map) = &self.lowered.map else {
            return mpcbf_runtime::step_affine(self, x, u, out);
        };
        let nx = self.dims.nx;
        for (o, t) in out.iter_mut().zip(&map.step) {
            *o = t.eval_with(|i| xu(x, u, nx, i));
        }
    }
    fn jacobian(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) {
        let Some(map) = &self.lowered.map else {
            a.iter_mut()
                .zip(&self.lowered.a_d)
                .for_each(|(o, v)| *o = *v);
            b.iter_mut()
                .zip(&self.lowered.b_d)
                .for_each(|(o, v)| *o = *v);
            return;
        };
        let nx = self.dims.nx;
        for (o, t) in a.iter_mut().zip(&map.jac_x) {
            *o = t.eval_with(|i| xu(x, u, nx, i));
        }
        for (o, t) in b.iter_mut().zip(&map.jac_u) {
            *o = t.eval_with(|i| xu(x, u, nx, i));
        }
    }
    fn local_law(&self, j: usize, x: &[f64], u: &mut [f64]) {
        mpcbf_runtime::backup_input(&self.terminal(j), x, u);
        let Some(set) = self.lowered.sets.get(j) else {
            return;
        };
        if let Some(law) = &set.law {
            for (ui, t) in u.iter_mut().zip(law) {
                *ui += t.eval_with(|k| match (x.get(k), set.center.get(k)) {
                    (Some(x), Some(c)) => x - c,
                    _ => f64::NAN,
                });
            }
        }
    }
    fn u_lower(&self) -> &[f64] {
        &self.lowered.u_lower
    }
    fn u_upper(&self) -> &[f64] {
        &self.lowered.u_upper
    }
    fn rows(&self) -> &[f64] {
        &self.lowered.input_rows
    }
    fn rows_rhs(&self) -> &[f64] {
        &self.lowered.input_rows_rhs
    }
    fn safe_kind(&self, i: usize) -> SafeKind {
        self.lowered.safe.get(i).map_or(SafeKind::Other, |c| c.kind)
    }
    fn safe_values(&self, x: &[f64], g: &mut [f64]) {
        for (gi, c) in g.iter_mut().zip(&self.lowered.safe) {
            *gi = c.g.eval(x);
        }
    }
    fn safe_gradient(&self, i: usize, x: &[f64], grad: &mut [f64]) {
        let Some(c) = self.lowered.safe.get(i) else {
            grad.fill(f64::NAN);
            return;
        };
        for (o, t) in grad.iter_mut().zip(&c.gradient) {
            *o = t.eval(x);
        }
    }
    fn safe_hessian(&self, i: usize, x: &[f64], hess: &mut [f64]) {
        let Some(c) = self.lowered.safe.get(i) else {
            hess.fill(f64::NAN);
            return;
        };
        for (o, t) in hess.iter_mut().zip(&c.hessian) {
            *o = t.eval(x);
        }
    }
    fn safe_hessian_constant(&self, i: usize) -> bool {
        self.lowered.safe.get(i).is_some_and(|c| c.hessian_constant)
    }
    fn terminal(&self, j: usize) -> TerminalSet<'_> {
        let [center, input, p, k] = match self.lowered.sets.get(j) {
            Some(s) => [&s.center, &s.input, &s.p, &s.k],
            None => {
                let [c, u, p, k] = &self.no_set;
                [c, u, p, k]
            }
        };
        TerminalSet {
            center,
            input,
            p,
            k,
        }
    }
    fn tube(&self) -> Option<mpcbf_runtime::Tube<'_>> {
        self.lowered.tube.as_ref().map(|t| mpcbf_runtime::Tube {
            gain: &t.gain,
            state: &t.state,
            safe: &t.safe,
            inputs: &t.inputs,
            rows: &t.rows,
        })
    }
    fn routes(&self) -> Option<mpcbf_runtime::Routes<'_>> {
        self.graph.as_ref().map(|g| mpcbf_runtime::Routes {
            goal: g.goal,
            next: &g.next,
            neighbors: &self.adjacency.0,
            neighbor_start: &self.adjacency.1,
            arrival: self.arrival.as_ref().map(Tables::view),
        })
    }
    fn goals(&self) -> usize {
        self.graph.as_ref().map_or(1, Graph::goal_count)
    }
    fn goal(&self, g: usize) -> Option<GoalData<'_>> {
        if g == 0 {
            let c = &self.lowered.cost;
            return Some(GoalData {
                state: &c.goal,
                input: &c.goal_input,
                routes: self.routes(),
            });
        }
        let graph = self.graph.as_ref()?.goal_graph(g)?;
        let set = self.lowered.sets.get(graph.goal)?;
        Some(GoalData {
            state: &set.center,
            input: &set.input,
            routes: Some(mpcbf_runtime::Routes {
                goal: graph.goal,
                next: &graph.next,
                neighbors: &self.adjacency.0,
                neighbor_start: &self.adjacency.1,
                arrival: self.goal_arrival.get(g - 1)?.as_ref().map(Tables::view),
            }),
        })
    }
    fn cost(&self) -> Cost<'_> {
        let c = &self.lowered.cost;
        Cost {
            q: &c.q,
            r: &c.r,
            s: &c.s,
            p: &c.p,
            goal: &c.goal,
            goal_input: &c.goal_input,
        }
    }
}

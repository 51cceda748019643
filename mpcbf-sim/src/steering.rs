//! Where a closed loop is sent while it runs (docs/simulate.md, "Goals and
//! references"): a scenario's goal switches, its reference trajectory, and
//! what the run reports about them.

use mpcbf_codegen::Compiled;
use mpcbf_dsl::Problem;
use mpcbf_dsl::problem::Mode;
use mpcbf_dsl::problem::Reference;
use mpcbf_runtime::{Controller, Dims, Goal, Model};
use serde::Serialize;

/// What a run is sent toward besides the spec's goal.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Steering {
    /// From each step on, the named goal (one of `mpc.goals`): the
    /// scenario's `goals`, or `simulate --goal NAME` from step 0.
    pub goals: Vec<(usize, String)>,
    /// The reference trajectory the controller's stage costs track.
    pub reference: Option<Reference>,
}

/// One leg of a run with goal switches: from the step it was set, the
/// goal, the arrival bound the controller proved, and when the state
/// reached the goal's island and the goal.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoalLeg {
    /// The goal's fixed point.
    pub goal: String,
    /// The step the goal was set at.
    pub from: usize,
    /// The route follower's bound on the steps from `from` to the goal
    /// (its ball of the spec's `goal_tolerance`, or its island when the
    /// goal's law has no count into the ball; `Controller::arrival` after
    /// the leg's first step, plus that step); `None`: nothing proven (no
    /// island with a bound reached during the leg's first step, or already
    /// arrived).
    pub bound: Option<usize>,
    /// The first step of the leg at which the state was in the goal's
    /// island (`h ≥ 0`).
    pub island_reached_at: Option<usize>,
    /// The first step of the leg at which `‖x − goal‖ ≤ goal_tol`.
    pub reached_at: Option<usize>,
}

/// The goal handle of a goal's name: its index in `mpc.goals` (`0` is the
/// spec's goal).
pub fn goal_index(problem: &Problem, name: &str) -> Option<usize> {
    if problem.mpc.goals.is_empty() {
        return (problem.mpc.goal_fixed_point.as_deref() == Some(name)).then_some(0);
    }
    problem.mpc.goals.iter().position(|g| g == name)
}

/// The goal's state (its fixed point's) for a goal's name.
pub fn goal_state(problem: &Problem, name: &str) -> Option<Vec<f64>> {
    problem
        .fixed_points
        .iter()
        .find(|f| f.name == name)
        .map(|f| f.state.clone())
}

/// The reference over the horizon from step `k`: states `x_ref,0 …
/// x_ref,N` at times `k … k + N` and inputs `u_ref,0 … u_ref,N−1` (the
/// goal's input), into `xs` ((N + 1)·n) and `us` (N·m); `goal` gives the
/// state's length.
pub fn reference_at(
    problem: &Problem,
    r: &Reference,
    goal: &[f64],
    goal_input: &[f64],
    k: usize,
    xs: &mut [f64],
    us: &mut [f64],
) {
    let n = goal.len();
    // Row `k + i` of a table, the last past its end.
    let row =
        |rows: &[Vec<f64>], i: usize| rows.get((k + i).min(rows.len().saturating_sub(1))).cloned();
    for (i, x) in xs.chunks_exact_mut(n).enumerate() {
        match r {
            Reference::Circle {
                radius,
                period,
                center,
            } => {
                // Seconds with a sample time, steps without (`Sampling::time_of`).
                let t = problem.sampling().time_of(k + i);
                let a = 2.0 * std::f64::consts::PI * t / period;
                x.fill(0.0);
                x[0] = center[0] + radius * a.cos();
                x[1] = center[1] + radius * a.sin();
            }
            Reference::Samples { states, .. } => match row(states, i) {
                Some(v) if v.len() == n => x.copy_from_slice(&v),
                _ => x.copy_from_slice(goal),
            },
        }
    }
    for (i, u) in us.chunks_exact_mut(goal_input.len()).enumerate() {
        match r {
            Reference::Samples { inputs, .. } if !inputs.is_empty() => match row(inputs, i) {
                Some(v) if v.len() == u.len() => u.copy_from_slice(&v),
                _ => u.copy_from_slice(goal_input),
            },
            _ => u.copy_from_slice(goal_input),
        }
    }
}

/// A run's steering as it goes: the goal of the moment and its island,
/// the legs so far, and the reference over the horizon.
pub(crate) struct Steerer<'a> {
    problem: &'a Problem,
    compiled: &'a Compiled,
    steering: &'a Steering,
    mode: Mode,
    /// The goal the run measures against now.
    pub(crate) goal: Vec<f64>,
    island: usize,
    pub(crate) legs: Vec<GoalLeg>,
    x_ref: Vec<f64>,
    u_ref: Vec<f64>,
    error: f64,
}

impl<'a> Steerer<'a> {
    pub(crate) fn new(c: &'a Compiled, steering: &'a Steering, mode: Mode, d: Dims) -> Self {
        Steerer {
            problem: &c.problem,
            compiled: c,
            steering,
            mode,
            goal: c.problem.mpc.goal.clone(),
            island: c.graph.goal,
            legs: Vec::new(),
            x_ref: vec![0.0; (d.horizon + 1) * d.nx],
            u_ref: vec![0.0; d.horizon * d.nu],
            error: 0.0,
        }
    }

    /// Before step `k` from `x`: this step's goal switch, if there is one
    /// (opening its leg), and the reference over the horizon.
    pub(crate) fn before_step<M: Model>(
        &mut self,
        k: usize,
        x: &[f64],
        ctl: &mut Controller<'_, M>,
    ) {
        if let Some((_, name)) = self.steering.goals.iter().find(|(at, _)| *at == k)
            && let Some(g) = goal_index(self.problem, name)
            && ctl.set_goal(Goal(g)).is_ok()
        {
            self.legs.push(GoalLeg {
                goal: name.clone(),
                from: k,
                bound: None,
                island_reached_at: None,
                reached_at: None,
            });
            if let Some(state) = goal_state(self.problem, name) {
                self.goal = state;
            }
            let graph = self.compiled.graph.goal_graph(g);
            self.island = graph.map_or(self.island, |g| g.goal);
        }
        if let (Some(r), Mode::Controller) = (&self.steering.reference, self.mode) {
            let input = goal_input(self.problem, &self.goal);
            reference_at(
                self.problem,
                r,
                &self.goal,
                &input,
                k,
                &mut self.x_ref,
                &mut self.u_ref,
            );
            self.error += distance(x, &self.x_ref[..x.len()]);
            // Finite by construction, and of the controller's lengths.
            let _ = ctl.set_reference(&self.x_ref, &self.u_ref);
        }
    }

    /// After step `k`: a leg opened at it takes the bound the controller
    /// proved (its arrival after the step, plus the step).
    pub(crate) fn after_step<M: Model>(&mut self, k: usize, ctl: &Controller<'_, M>) {
        if let Some(leg) = self.legs.last_mut().filter(|l| l.from == k) {
            leg.bound = ctl.arrival().map(|b| b + 1);
        }
    }

    /// After step `k` took the plant to `x`: whether the leg arrived.
    pub(crate) fn after_state<M: Model>(&mut self, k: usize, x: &[f64], model: &M, tol: f64) {
        if let Some(leg) = self.legs.last_mut() {
            if leg.island_reached_at.is_none() && model.h(self.island, x) >= 0.0 {
                leg.island_reached_at = Some(k + 1);
            }
            if leg.reached_at.is_none() && distance(x, &self.goal) <= tol {
                leg.reached_at = Some(k + 1);
            }
        }
    }

    /// The mean distance to the reference over `steps` steps, if there was one.
    pub(crate) fn reference_error(&self, steps: usize) -> Option<f64> {
        self.steering
            .reference
            .as_ref()
            .map(|_| self.error / steps.max(1) as f64)
    }
}

/// The equilibrium input of a goal state: its fixed point's, else the
/// spec's goal input.
fn goal_input(problem: &Problem, goal: &[f64]) -> Vec<f64> {
    problem
        .fixed_points
        .iter()
        .find(|f| f.state == goal)
        .map_or_else(|| problem.mpc.goal_input.clone(), |f| f.input.clone())
}

/// A reference from CSV text (`simulate --reference FILE`): one row per
/// step, `n` state values and optionally `m` input values, separated by
/// commas; blank lines, lines starting with `#` and a first line that is
/// not numbers (a header) are skipped. The error names the line.
pub fn reference_from_csv(text: &str, n: usize, m: usize) -> Result<Reference, String> {
    let (mut states, mut inputs) = (Vec::new(), Vec::new());
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let values: Result<Vec<f64>, _> =
            line.split(',').map(|v| v.trim().parse::<f64>()).collect();
        let values = match values {
            Ok(v) => v,
            Err(_) if states.is_empty() && i == 0 => continue,
            Err(e) => return Err(format!("line {}: {e}: `{line}`", i + 1)),
        };
        if values.iter().any(|v| !v.is_finite()) {
            return Err(format!("line {}: a value that is not finite", i + 1));
        }
        match values.len() {
            l if l == n => states.push(values),
            l if l == n + m => {
                inputs.push(values[n..].to_vec());
                states.push(values[..n].to_vec());
            }
            l => {
                return Err(format!(
                    "line {}: {l} values; a row has the {n} states, or the {n} states and the {m} inputs",
                    i + 1
                ));
            }
        }
    }
    if states.is_empty() {
        return Err("no rows".to_string());
    }
    if !inputs.is_empty() && inputs.len() != states.len() {
        return Err("some rows have inputs and some do not".to_string());
    }
    Ok(Reference::Samples { states, inputs })
}

/// The Euclidean distance of two states.
pub(crate) fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

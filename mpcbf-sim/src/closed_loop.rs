//! Closed-loop simulation on the exact discretized model, for the CLI's
//! `simulate`, `compare`, `roa` and `montecarlo` commands.
//!
//! Every controller here is the runtime's [`Controller`] over the
//! interpreted model, so the baselines share the solver, the warm starts
//! and the verification with MPCBF and differ only in what the paper
//! varies:
//! - **mpcbf**: the spec's horizon with the terminal sets (eq. 9 or 10);
//! - **classic**: the same horizon without terminal sets (classic MPC);
//! - **classic-long**: no terminal sets, a long horizon (default 100);
//! - **cbf**: horizon 1 with the terminal sets, i.e. the one-step discrete
//!   CBF condition `x_{k+1} ∈ C_j`: CBF-only control, which can act only
//!   where a set already contains the state.
//!
//! The report of a run is a public JSON contract (docs/simulate.md).

use std::time::Instant;

use mpcbf_dsl::Problem;
use mpcbf_dsl::problem::Mode;
use mpcbf_runtime::{Controller, Model, Settings, Status, StepWork, Switches, workspace_len};
use serde::Serialize;

pub use crate::plant::{ContinuousPlant, Draw, Plant, PlantError, check_plant};
use crate::plant::{Disturbance, disturb, disturbance_box};
use crate::steering::{Steerer, distance};
use mpcbf_codegen::Compiled;
use mpcbf_codegen::{Certificate, Verified};

/// Which controller a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Kind {
    /// MPCBF: the spec's horizon and the terminal sets.
    Mpcbf,
    /// Classic MPC: the spec's horizon, no terminal set.
    Classic,
    /// Classic MPC with a long horizon ([`Options::long_horizon`]).
    ClassicLong,
    /// CBF-only: horizon one with the terminal sets.
    Cbf,
    /// MPCBF without the tube of a declared disturbance: the nominal
    /// controller, safe only for the exact model (the comparison baseline
    /// for robust specs; the same as `Mpcbf` for the others).
    MpcbfNominal,
}

impl Kind {
    /// Every kind, in report order.
    pub const ALL: [Kind; 4] = [Kind::Mpcbf, Kind::Classic, Kind::ClassicLong, Kind::Cbf];

    /// The kinds `compare` runs for `problem`: [`Kind::ALL`], and the
    /// nominal MPCBF beside the robust one when the spec declares a
    /// disturbance.
    pub fn for_problem(problem: &Problem) -> Vec<Kind> {
        let mut kinds = Kind::ALL.to_vec();
        if problem.disturbance.is_some() {
            kinds.insert(1, Kind::MpcbfNominal);
        }
        kinds
    }

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Mpcbf => "mpcbf",
            Kind::Classic => "classic",
            Kind::ClassicLong => "classic-long",
            Kind::Cbf => "cbf",
            Kind::MpcbfNominal => "mpcbf-nominal",
        }
    }

    /// Whether the last predicted state must lie in a terminal set.
    pub fn terminal_sets(self) -> bool {
        matches!(self, Kind::Mpcbf | Kind::Cbf | Kind::MpcbfNominal)
    }

    /// The horizon it plans over.
    pub fn horizon(self, problem: &Problem, opts: &Options) -> usize {
        match self {
            Kind::Mpcbf | Kind::Classic | Kind::MpcbfNominal => problem.mpc.horizon,
            Kind::ClassicLong => opts.long_horizon,
            Kind::Cbf => 1,
        }
    }
}

/// Simulation settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// The goal counts as reached once `‖x − goal‖ ≤ goal_tol`. Default 0.05.
    pub goal_tol: f64,
    /// The horizon of `classic-long`. Default 100.
    pub long_horizon: usize,
    /// Keep the predicted plan of every this many steps (for plots); 0
    /// keeps none. Default 10.
    pub plan_every: usize,
    /// Model mismatch: every step adds a disturbance drawn uniformly from
    /// `[−d, d]` to each state of the plant (not of the model the
    /// controller plans with). Default 0: the exact model.
    pub disturbance: f64,
    /// The seed of the disturbance. Default 1.
    pub seed: u64,
    /// Draw the disturbance from the box the spec declares (its
    /// `disturbance` section) instead of `[−d, d]`. Default `false`.
    pub from_spec: bool,
    /// How each step's disturbance is drawn from its box. Default uniform.
    pub draw: Draw,
    /// What the plant is. Default: the discrete-time model the controller
    /// plans with and the certificate covers.
    pub plant: Plant,
    /// Whether MPCBF follows the island graph's routes
    /// (`mpcbf_runtime::Switches::route`). Default `true`. The CBF-only
    /// baseline never does: it is the paper's, a horizon of one step.
    pub route: bool,
    /// Whether routed MPCBF keeps the route follower's arrival bound
    /// (`mpcbf_runtime::Switches::follow`). Default `true`.
    pub follow: bool,
    /// Whether the plan's set is first tried by the warm step
    /// (`mpcbf_runtime::Switches::warm_step`). Default `true`; off runs the
    /// interior point on every subproblem.
    pub warm_step: bool,
    /// The controller's settings. Default `Settings::default()`, firmware's.
    pub settings: Settings,
}

impl Options {
    /// What the plant reads of these options: the disturbance and its draw.
    pub(crate) fn disturbance_draw(&self) -> Disturbance {
        Disturbance {
            amplitude: self.disturbance,
            from_spec: self.from_spec,
            draw: self.draw,
        }
    }
}

impl Default for Options {
    fn default() -> Self {
        Options {
            goal_tol: 5e-2,
            long_horizon: 100,
            plan_every: 10,
            disturbance: 0.0,
            seed: 1,
            from_spec: false,
            draw: Draw::Uniform,
            plant: Plant::Model,
            route: true,
            follow: true,
            warm_step: true,
            settings: Settings::default(),
        }
    }
}

/// Where a run starts and what it does.
#[derive(Debug, Clone, PartialEq)]
pub struct Start {
    /// A scenario's name, or `x0` for a start given on the command line.
    pub label: String,
    /// The start state.
    pub x0: Vec<f64>,
    /// Controller (eq. 9) or safety filter (eq. 10).
    pub mode: Mode,
    /// The reference input a filter filters; `None` means the nominal
    /// reference, the goal set's local law clamped into the input bounds
    /// (a controller that ignores the obstacles).
    pub u_ref: Option<Vec<f64>>,
    /// Control steps.
    pub steps: usize,
    /// Goal switches and a reference ([`crate::steering`]); none by default.
    pub steering: crate::steering::Steering,
}

/// The spec's scenarios as starts.
pub fn scenarios(problem: &Problem) -> Vec<Start> {
    problem
        .scenarios
        .iter()
        .map(|s| Start {
            label: s.name.clone(),
            x0: s.x0.clone(),
            mode: s.mode,
            u_ref: s.reference_input.clone(),
            steps: s.steps,
            steering: crate::steering::Steering {
                goals: s.goals.clone(),
                reference: s.reference.clone(),
            },
        })
        .collect()
}

/// How often each status occurred.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StatusCounts {
    /// A new verified plan was applied.
    pub optimal: usize,
    /// A plan verified over the horizon only (classic baselines).
    pub horizon_only: usize,
    /// The shifted previous plan was applied (Theorem 1).
    pub fallback: usize,
    /// A terminal set's local law was applied.
    pub backup_law: usize,
    /// The route follower applied a verified plan of its own (docs/routing.md, "Arrival").
    pub follower: usize,
    /// No verified plan; a best-effort input was applied.
    pub not_certified: usize,
    /// The state was not finite.
    pub invalid_state: usize,
}

impl StatusCounts {
    fn add(&mut self, s: &Status) {
        match s {
            Status::Optimal { .. } => self.optimal += 1,
            Status::HorizonOnly { .. } => self.horizon_only += 1,
            Status::Fallback { .. } => self.fallback += 1,
            Status::BackupLaw { .. } => self.backup_law += 1,
            Status::Follower { .. } => self.follower += 1,
            Status::NotCertified { .. } => self.not_certified += 1,
            Status::InvalidState => self.invalid_state += 1,
        }
    }
}

/// Median and maximum of the controller's wall time per step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Timing {
    /// Median, µs.
    pub median_us: f64,
    /// Maximum, µs.
    pub max_us: f64,
}

/// The summary of one closed-loop run (see docs/simulate.md).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    /// `mpcbf`, `classic`, `classic-long` or `cbf`.
    pub controller: String,
    /// `controller` or `filter`.
    pub mode: String,
    /// The scenario's name, or `x0`.
    pub start: String,
    /// The start state.
    pub x0: Vec<f64>,
    /// Control steps simulated.
    pub steps: usize,
    /// The horizon the controller planned over.
    pub horizon: usize,
    /// The bound of the plant disturbance, the largest half-width of its
    /// box (0: the exact model).
    pub disturbance: f64,
    /// How it was drawn: `uniform`, `vertex` or `adversarial`.
    pub disturbance_draw: String,
    /// Whether it was drawn from the spec's declared box.
    pub disturbance_from_spec: bool,
    /// The plant: `model` (the discrete-time model) or `continuous` (the
    /// continuous-time field integrated by RK4).
    pub plant: String,
    /// The largest one-step gap between the plant and the model the
    /// controller plans with, `max_k ‖x_{k+1} − f_d(x_k, u_k)‖∞` before
    /// any added disturbance: 0 on the model plant.
    pub plant_gap: f64,
    /// Whether the certificate covers this plant: always on the model, and
    /// on the continuous plant only for a spec with `plant = continuous`
    /// (docs/robust.md). About the plant alone; [`RunReport::covered`]
    /// says whether this run's controller is covered on it.
    pub plant_certified: bool,
    /// Whether the certificate's guarantee covers this run: this
    /// controller, on this plant, under this disturbance ([`covered`]).
    /// The baselines without terminal sets never are.
    pub covered: bool,
    /// Steps after which the state was outside the safe set (some
    /// `g_i(x_k) < 0`, k = 1..steps).
    pub violations: usize,
    /// On the continuous plant: samples whose path left the safe set at some
    /// RK4 substep (the state at the end of the sample included).
    pub violations_between_samples: usize,
    /// The least safe-set margin `min_k min_i g_i(x_k)` over the run.
    pub min_margin: f64,
    /// How often each status occurred.
    pub statuses: StatusCounts,
    /// Steps without a verified plan: `not_certified` plus `invalid_state`.
    pub infeasible_steps: usize,
    /// The first k with `‖x_k − goal‖ ≤ goal_tol`, if any.
    pub goal_reached_at: Option<usize>,
    /// The closed-loop cost with the spec's weights:
    /// `Σ_k (x_k − goal)ᵀQ(x_k − goal) + (u_k − u_goal)ᵀR(u_k − u_goal) + Δu_kᵀSΔu_k`.
    pub cost: f64,
    /// Wall time of the controller per step.
    pub solve_time: Timing,
    /// Steps whose wall time exceeded the spec's sample time `dt` on this
    /// machine (`None` without a `dt`): a real-time overrun, measured on
    /// the interpreted model.
    pub steps_over_dt: Option<usize>,
    /// The last state.
    pub final_state: Vec<f64>,
    /// The islands the verified plans ended in, in the order the run
    /// visited them (each change of terminal set once): the route the run
    /// took, e.g. `west → north → east`.
    pub islands: Vec<String>,
    /// The islands the stage costs tracked on routes to the goal's island
    /// (the waypoints, in order; empty when every step tracked the goal).
    pub waypoints: Vec<String>,
    /// With goal switches: each leg, its goal, its proven bound and when
    /// it arrived (absent without switches).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub goals: Vec<crate::steering::GoalLeg>,
    /// With a reference: the mean of `‖x_k − x_ref(k)‖` over the run
    /// (absent without one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_error: Option<f64>,
}

/// A plan the controller predicted, kept for plots.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The step it was made at.
    pub step: usize,
    /// `x_{0|k} … x_{N|k}`.
    pub states: Vec<Vec<f64>>,
    /// The terminal set it ends in, if any.
    pub set: Option<usize>,
}

/// Everything a run produced, for plots.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// `x_0 … x_steps`.
    pub states: Vec<Vec<f64>>,
    /// `u_0 … u_{steps−1}`.
    pub inputs: Vec<Vec<f64>>,
    /// The status of every step.
    pub statuses: Vec<Status>,
    /// The island every step's costs tracked on its route to the goal's
    /// (`None`: the goal itself; [`Controller::waypoint`]).
    pub waypoints: Vec<Option<usize>>,
    /// `min_i g_i(x_k)` for every state.
    pub margins: Vec<f64>,
    /// On the continuous plant, per sample, the least margin over its RK4
    /// substeps (empty on the model).
    pub between: Vec<f64>,
    /// `h_j(x_k)` for every state and set.
    pub h: Vec<Vec<f64>>,
    /// Predicted plans, every [`Options::plan_every`] steps.
    pub predictions: Vec<Prediction>,
    /// Wall time per step, µs.
    pub solve_us: Vec<f64>,
    /// The work of every step (subproblems and interior-point iterations):
    /// unlike the wall time, the same on every machine and every run, so
    /// solver changes are compared by it (`tests/examples/loop_work.rs`).
    pub work: Vec<StepWork>,
}

/// The nominal reference of a filter: the goal set's local law, clamped.
fn nominal(problem: &Problem, cert: &Certificate, x: &[f64]) -> Vec<f64> {
    let goal = &problem.mpc.goal;
    let set = cert
        .sets
        .iter()
        .min_by(|a, b| distance(&a.center, goal).total_cmp(&distance(&b.center, goal)))
        .expect("a verified certificate has a set");
    let (lo, hi) = (problem.u_lower(), problem.u_upper());
    (0..problem.m())
        .map(|i| {
            let v: f64 = set.input[i]
                + (0..problem.n())
                    .map(|k| set.k[(i, k)] * (x[k] - set.center[k]))
                    .sum::<f64>();
            v.clamp(lo[i], hi[i])
        })
        .collect()
}

/// The stage cost of the closed loop with the spec's weights.
fn stage_cost(problem: &Problem, x: &[f64], u: &[f64], u_prev: Option<&[f64]>) -> f64 {
    let w = &problem.mpc.weights;
    let quad = |m: &nalgebra::DMatrix<f64>, v: &[f64]| -> f64 {
        let mut acc = 0.0;
        for i in 0..v.len() {
            for j in 0..v.len() {
                acc += v[i] * m[(i, j)] * v[j];
            }
        }
        acc
    };
    let dx: Vec<f64> = x
        .iter()
        .zip(&problem.mpc.goal)
        .map(|(a, b)| a - b)
        .collect();
    let du: Vec<f64> = u
        .iter()
        .zip(&problem.mpc.goal_input)
        .map(|(a, b)| a - b)
        .collect();
    let mut c = quad(&w.state, &dx) + quad(&w.input, &du);
    if let Some(p) = u_prev {
        let r: Vec<f64> = u.iter().zip(p).map(|(a, b)| a - b).collect();
        c += quad(&w.rate, &r);
    }
    c
}

fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Runs one closed loop of a compiled spec on its plant (the exact
/// discretized model unless `opts` says otherwise).
pub fn run(c: &Compiled, kind: Kind, start: &Start, opts: &Options) -> (RunReport, Trace) {
    let (problem, cert) = (&c.problem, &c.certificate);
    let horizon = kind.horizon(problem, opts);
    let model = c.model().with_horizon(horizon);
    let d = model.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let switches = Switches {
        terminal_sets: kind.terminal_sets(),
        robust: kind != Kind::MpcbfNominal,
        route: opts.route && kind != Kind::Cbf,
        follow: opts.follow,
        warm_step: opts.warm_step,
        ..Switches::FIRMWARE
    };
    let noise = disturbance_box(problem, &opts.disturbance_draw());
    // The continuous plant, built once: `None` for the model, or for a
    // plant the spec cannot have (`check_plant`, which callers run first).
    let continuous = match opts.plant {
        Plant::Continuous { substeps } if substeps > 0 => ContinuousPlant::of(problem).ok(),
        _ => None,
    };
    let mut ctl =
        Controller::new(model.clone(), &mut buf, opts.settings).expect("dimensions were validated");
    ctl.set_switches(switches);
    let mut x = start.x0.clone();
    let mut trace = Trace {
        states: vec![x.clone()],
        inputs: Vec::new(),
        statuses: Vec::new(),
        waypoints: Vec::new(),
        margins: vec![problem.safe_margin(&x)],
        between: Vec::new(),
        h: vec![(0..d.n_sets).map(|j| model.h(j, &x)).collect()],
        predictions: Vec::new(),
        solve_us: Vec::new(),
        work: Vec::new(),
    };
    let mut counts = StatusCounts::default();
    let mut cost = 0.0;
    let mut u = vec![0.0; d.nu];
    let mut next = vec![0.0; d.nx];
    let mut steer = Steerer::new(c, &start.steering, start.mode, d);
    let mut goal_reached_at = (distance(&x, &steer.goal) <= opts.goal_tol).then_some(0);
    let mut rng = crate::region::rng(opts.seed);
    let mut plant_gap = 0.0f64;
    for k in 0..start.steps {
        steer.before_step(k, &x, &mut ctl);
        let t = Instant::now();
        let status = match start.mode {
            Mode::Controller => ctl.step(&x, &mut u),
            Mode::Filter => {
                let r = start
                    .u_ref
                    .clone()
                    .unwrap_or_else(|| nominal(problem, cert.get(), &x));
                ctl.filter(&x, &r, &mut u)
            }
        };
        trace.solve_us.push(t.elapsed().as_secs_f64() * 1e6);
        steer.after_step(k, &ctl);
        trace.work.push(ctl.last_work());
        counts.add(&status);
        trace.waypoints.push(ctl.waypoint());
        if opts.plan_every > 0
            && k % opts.plan_every == 0
            && let Some(plan) = ctl.plan()
        {
            trace.predictions.push(Prediction {
                step: k,
                states: plan.states.chunks(d.nx).map(<[f64]>::to_vec).collect(),
                set: (plan.set < d.n_sets).then_some(plan.set),
            });
        }
        cost += stage_cost(problem, &x, &u, trace.inputs.last().map(Vec::as_slice));
        model.step(&x, &u, &mut next);
        if let (Plant::Continuous { substeps }, Some(plant)) = (opts.plant, &continuous) {
            let (actual, least) = plant.path(&x, &u, substeps);
            trace.between.push(least);
            plant_gap = plant_gap.max(gap(&actual, &next));
            next.copy_from_slice(&actual);
        }
        if let Some((lo, hi)) = &noise {
            disturb(
                problem,
                &opts.disturbance_draw(),
                (lo, hi),
                &mut rng,
                &mut next,
            );
        }
        std::mem::swap(&mut x, &mut next);
        trace.inputs.push(u.clone());
        trace.statuses.push(status);
        trace.margins.push(problem.safe_margin(&x));
        trace
            .h
            .push((0..d.n_sets).map(|j| model.h(j, &x)).collect());
        trace.states.push(x.clone());
        if goal_reached_at.is_none() && distance(&x, &steer.goal) <= opts.goal_tol {
            goal_reached_at = Some(k + 1);
        }
        steer.after_state(k, &x, &model, opts.goal_tol);
    }
    let end = Outcome {
        horizon,
        noise,
        counts,
        cost,
        goal_reached_at,
        plant_gap,
        x,
        reference_error: steer.reference_error(start.steps),
        legs: steer.legs,
    };
    let report = report_of(c, kind, start, opts, &trace, end);
    (report, trace)
}

/// What a run ends with, besides its trace.
struct Outcome {
    horizon: usize,
    noise: Option<(Vec<f64>, Vec<f64>)>,
    counts: StatusCounts,
    cost: f64,
    goal_reached_at: Option<usize>,
    plant_gap: f64,
    x: Vec<f64>,
    legs: Vec<crate::steering::GoalLeg>,
    reference_error: Option<f64>,
}

/// The report of a run from its trace and its outcome.
fn report_of(
    c: &Compiled,
    kind: Kind,
    start: &Start,
    opts: &Options,
    trace: &Trace,
    end: Outcome,
) -> RunReport {
    let (problem, cert) = (&c.problem, &c.certificate);
    let after = &trace.margins[1..];
    RunReport {
        controller: kind.name().to_string(),
        mode: match start.mode {
            Mode::Controller => "controller",
            Mode::Filter => "filter",
        }
        .to_string(),
        start: start.label.clone(),
        x0: start.x0.clone(),
        steps: start.steps,
        horizon: end.horizon,
        disturbance: end.noise.as_ref().map_or(0.0, |(lo, hi)| {
            lo.iter()
                .zip(hi)
                .map(|(l, h)| l.abs().max(h.abs()))
                .fold(0.0, f64::max)
        }),
        disturbance_draw: opts.draw.name().to_string(),
        disturbance_from_spec: opts.from_spec,
        plant: match check_plant(problem, opts.plant) {
            Ok(()) => opts.plant.name(),
            Err(_) => Plant::Model.name(),
        }
        .to_string(),
        plant_gap: end.plant_gap,
        plant_certified: match opts.plant {
            Plant::Model => true,
            Plant::Continuous { .. } => {
                problem.discretization.plant == mpcbf_dsl::problem::Plant::Continuous
            }
        },
        covered: covered(problem, kind, opts),
        violations: after.iter().filter(|m| !(**m >= 0.0)).count(),
        violations_between_samples: trace.between.iter().filter(|m| !(**m >= 0.0)).count(),
        min_margin: after.iter().copied().fold(f64::INFINITY, f64::min),
        statuses: end.counts,
        infeasible_steps: end.counts.not_certified + end.counts.invalid_state,
        goal_reached_at: end.goal_reached_at,
        cost: end.cost,
        solve_time: Timing {
            median_us: median(&trace.solve_us),
            max_us: trace.solve_us.iter().copied().fold(0.0, f64::max),
        },
        steps_over_dt: problem
            .sampling()
            .seconds()
            .map(|dt| trace.solve_us.iter().filter(|us| **us * 1e-6 > dt).count()),
        final_state: end.x,
        // The route as the run took it: each change of island once.
        islands: names(
            cert,
            &changes(trace.statuses.iter().filter_map(|s| match s {
                Status::Optimal { set, .. } | Status::Fallback { set, .. } => Some(*set),
                _ => None,
            })),
        ),
        waypoints: names(cert, &changes(trace.waypoints.iter().flatten().copied())),
        goals: end.legs,
        reference_error: end.reference_error,
    }
}

/// Whether the certificate covers a run of `kind` under `opts`: what the
/// run's plant adds to the model must be inside what the controller plans
/// for. MPCBF plans with the tube, which holds the declared box and, with
/// `plant = continuous`, the sampling gap; the nominal MPCBF and CBF-only
/// (horizon one, for which no tube is built) plan for the exact model
/// alone; classic MPC has no terminal set, so nothing holds beyond its
/// horizon.
pub fn covered(problem: &Problem, kind: Kind, opts: &Options) -> bool {
    use mpcbf_dsl::problem::Plant as Certified;
    let spec_continuous = problem.discretization.plant == Certified::Continuous;
    let continuous =
        matches!(opts.plant, Plant::Continuous { .. }) && check_plant(problem, opts.plant).is_ok();
    // The box the run draws from, as half-widths (none: no noise).
    let noise: Vec<f64> = match disturbance_box(problem, &opts.disturbance_draw()) {
        Some((lo, hi)) => lo
            .iter()
            .zip(&hi)
            .map(|(l, h)| l.abs().max(h.abs()))
            .collect(),
        None => Vec::new(),
    };
    match kind {
        Kind::Classic | Kind::ClassicLong => false,
        Kind::Cbf | Kind::MpcbfNominal => !continuous && noise.is_empty(),
        Kind::Mpcbf => {
            let declared = problem
                .disturbance
                .as_ref()
                .map_or_else(|| vec![0.0; problem.n()], |w| w.half_width());
            let inside = noise.iter().zip(&declared).all(|(n, d)| n <= d);
            (!continuous || spec_continuous) && (noise.is_empty() || inside)
        }
    }
}

/// The entries of `it` that differ from the one before.
fn changes(it: impl Iterator<Item = usize>) -> Vec<usize> {
    let mut v: Vec<usize> = Vec::new();
    for j in it {
        if v.last() != Some(&j) {
            v.push(j);
        }
    }
    v
}

/// The largest entrywise distance of two states.
fn gap(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// The fixed points of set indices.
fn names(cert: &Verified<Certificate>, sets: &[usize]) -> Vec<String> {
    sets.iter()
        .map(|&j| {
            cert.get()
                .sets
                .get(j)
                .map_or_else(|| format!("set {j}"), |s| s.fixed_point.clone())
        })
        .collect()
}

//! A run's trajectory as per-step arrays: what `mpcbf-gen simulate --json
//! --trajectory` prints beside each run's summary and what the Python
//! package turns into numpy arrays. Both read this one type, so the two
//! agree to the bit (floats go through `serde_json` with
//! `float_roundtrip`). The fields are a public contract
//! (docs/simulate.md, "Trajectories").

use mpcbf_codegen::Compiled;
use mpcbf_runtime::Status;
use serde::Serialize;

use crate::closed_loop::{RunReport, Trace};

/// A run's summary with its trajectory: one entry of `simulate --json
/// --trajectory`'s list.
#[derive(Debug, Clone, Serialize)]
pub struct RunWithTrajectory<'a> {
    /// The summary (docs/simulate.md), its fields at the top level.
    #[serde(flatten)]
    pub report: &'a RunReport,
    /// The per-step arrays.
    pub trajectory: Trajectory,
}

/// The per-step record of one closed loop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trajectory {
    /// The sample time in seconds, or `None` for a discrete-time spec
    /// without `dt` (then `t` counts steps).
    pub dt: Option<f64>,
    /// `t_k = k·dt` (or `k` without a `dt`), k = 0..steps: one entry per
    /// state.
    pub t: Vec<f64>,
    /// `x_0 … x_steps`: steps + 1 rows, the final state included.
    pub x: Vec<Vec<f64>>,
    /// `u_0 … u_{steps−1}`: the input applied at each step.
    pub u: Vec<Vec<f64>>,
    /// Each step's status ([`status_name`]).
    pub status: Vec<&'static str>,
    /// Whether each step's input was certified safe
    /// ([`Status::is_certified`]).
    pub certified: Vec<bool>,
    /// Each step's result: the least safe-set margin `min_i g_i(x_{k+1})`
    /// of the state the step led to (negative: unsafe), so that
    /// `violations` counts the negative entries.
    pub margin: Vec<f64>,
    /// On the continuous plant, each sample's least margin over its RK4
    /// substeps; empty on the model.
    pub margin_between: Vec<f64>,
    /// The index of the terminal set each step's applied plan ends in (or
    /// whose law was applied), into `sets`; `None` without one.
    pub set: Vec<Option<usize>>,
    /// The island each step's costs tracked on its route to the goal's
    /// (an index into `sets`); `None` when it tracked the goal.
    pub waypoint: Vec<Option<usize>>,
    /// The sets' fixed points, in certificate order: what `set` and
    /// `waypoint` index.
    pub sets: Vec<String>,
}

impl Trajectory {
    /// The trajectory of a run's trace.
    pub fn of(c: &Compiled, trace: &Trace) -> Trajectory {
        let sampling = c.problem.sampling();
        Trajectory {
            dt: sampling.seconds(),
            t: (0..trace.states.len())
                .map(|k| sampling.time_of(k))
                .collect(),
            x: trace.states.clone(),
            u: trace.inputs.clone(),
            status: trace.statuses.iter().map(status_name).collect(),
            certified: trace.statuses.iter().map(Status::is_certified).collect(),
            margin: trace.margins.iter().skip(1).copied().collect(),
            margin_between: trace.between.clone(),
            set: trace.statuses.iter().map(status_set).collect(),
            waypoint: trace.waypoints.clone(),
            sets: c
                .certificate
                .get()
                .sets
                .iter()
                .map(|s| s.fixed_point.clone())
                .collect(),
        }
    }
}

/// A status's name in reports: the field names of
/// [`crate::closed_loop::StatusCounts`] (`optimal`, `fallback`, …).
pub fn status_name(s: &Status) -> &'static str {
    match s {
        Status::Optimal { .. } => "optimal",
        Status::HorizonOnly { .. } => "horizon_only",
        Status::Fallback { .. } => "fallback",
        Status::BackupLaw { .. } => "backup_law",
        Status::Follower { .. } => "follower",
        Status::NotCertified { .. } => "not_certified",
        Status::InvalidState => "invalid_state",
    }
}

/// The terminal set a status names, if any.
pub fn status_set(s: &Status) -> Option<usize> {
    match *s {
        Status::Optimal { set, .. }
        | Status::Fallback { set, .. }
        | Status::BackupLaw { set, .. }
        | Status::Follower { set, .. } => Some(set),
        Status::HorizonOnly { .. } | Status::NotCertified { .. } | Status::InvalidState => None,
    }
}

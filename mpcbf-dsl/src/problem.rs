//! The validated problem model: everything the later passes need, in typed
//! form, and nothing about any solver.
//!
//! `mpcbf-gen check --json` prints this model; docs/json-model.md documents
//! every field. It is a public contract: fields are only ever added, and
//! `format_version` changes when a meaning changes.

use std::collections::BTreeMap;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::poly::Polynomial;

/// The version of the JSON layout of [`Problem`].
pub const FORMAT_VERSION: u32 = 1;

/// A validated spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Problem {
    /// Layout version of this model, currently [`FORMAT_VERSION`].
    pub format_version: u32,
    /// The system's name from `system NAME`.
    pub name: String,
    /// SHA-256 of the spec's bytes, in lowercase hex.
    pub spec_sha256: String,
    /// State names, in order; the state vector is indexed this way.
    pub states: Vec<String>,
    /// Input names, in order.
    pub inputs: Vec<String>,
    /// The user's named constants with their values.
    pub constants: BTreeMap<String, f64>,
    /// The dynamics as written in the spec.
    pub dynamics: Dynamics,
    /// How the model is brought to discrete time.
    pub discretization: Discretization,
    /// The discrete-time model `x⁺ = A x + B u + c` that synthesis, the
    /// runtime and the generated code all use. For polynomial dynamics it
    /// is the map's part of degree ≤ 1 in the states about the origin
    /// (`c = f_d(0)`, `A = ∂f_d/∂x(0)`, `B = g_d(0)`), and the whole map
    /// is [`Problem::polynomial`].
    pub discrete: Affine,
    /// Polynomial control-affine dynamics, `ẋ = f(x) + g(x) u` or
    /// `x⁺ = f(x) + g(x) u`, with the discrete-time map every later stage
    /// uses. Absent from the JSON for matrix dynamics.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub polynomial: Option<PolynomialDynamics>,
    /// The safe set `X_s`: every constraint `g_i(x) >= 0` holds.
    pub safe_set: Vec<SafeConstraint>,
    /// Lower and upper bound of every input.
    pub input_bounds: Vec<InputBound>,
    /// Extra polytopic input constraints `a·u <= b`.
    pub input_rows: Vec<InputRow>,
    /// The bound on the additive disturbance of the discrete-time model,
    /// `x⁺ = A x + B u + c + w` with `w ∈ W`, if the spec declares one.
    /// Absent from the JSON when the spec has no `disturbance` section.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance: Option<Disturbance>,
    /// The fixed points around which invariant sets are synthesized.
    pub fixed_points: Vec<FixedPoint>,
    /// The predictive controller's settings.
    pub mpc: Mpc,
    /// Closed-loop runs the CLI simulates.
    pub scenarios: Vec<Scenario>,
    /// Where the spec wrote what the later passes may fail on, so that
    /// their failures are located diagnostics too. Not part of the JSON:
    /// a problem read back from it has an empty map, and those failures
    /// are then reported without a location.
    #[serde(skip)]
    pub source: SourceMap,
    /// `auto` grid points of polynomial dynamics left out, with why: where
    /// Newton's method found no equilibrium, its matrix was singular, or
    /// the equilibrium input is not admissible. Reported by `check`; not
    /// part of the JSON model.
    #[serde(skip)]
    pub auto_skipped: Vec<(String, String)>,
}

/// The spec's text and the spans of the parts that synthesis, routing and
/// generation report on.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SourceMap {
    /// The file name shown in diagnostics.
    pub file: String,
    /// The spec's text (shared: problems are cloned per simulation).
    pub text: std::sync::Arc<str>,
    /// Per fixed point, in [`Problem::fixed_points`]' order: its entry, or
    /// for a point placed by `auto`, the `auto` entry.
    pub fixed_points: Vec<crate::diag::Span>,
    /// The `disturbance` section's keyword.
    pub disturbance: Option<crate::diag::Span>,
    /// The `input_constraints` section's keyword.
    pub input_constraints: Option<crate::diag::Span>,
    /// The `safe_set` section's keyword.
    pub safe_set: Option<crate::diag::Span>,
    /// The value of `dt`.
    pub dt: Option<crate::diag::Span>,
    /// The value of the MPC horizon.
    pub horizon: Option<crate::diag::Span>,
}

impl SourceMap {
    /// The span of fixed point `j`, if the map has one.
    pub fn fixed_point(&self, j: usize) -> Option<crate::diag::Span> {
        self.fixed_points.get(j).copied()
    }

    /// Diagnostics against this spec's text.
    pub fn diagnostics(&self, errors: Vec<crate::diag::Diagnostic>) -> crate::diag::Diagnostics {
        crate::diag::Diagnostics {
            file: self.file.clone(),
            source: self.text.to_string(),
            errors,
        }
    }
}

impl Problem {
    /// Number of states, `n`.
    pub fn n(&self) -> usize {
        self.states.len()
    }

    /// Number of inputs, `m`.
    pub fn m(&self) -> usize {
        self.inputs.len()
    }

    /// The lower bounds of the inputs, in input order.
    pub fn u_lower(&self) -> Vec<f64> {
        self.input_bounds.iter().map(|b| b.lower).collect()
    }

    /// The upper bounds of the inputs, in input order.
    pub fn u_upper(&self) -> Vec<f64> {
        self.input_bounds.iter().map(|b| b.upper).collect()
    }

    /// The smallest safe-set value `min_i g_i(x)`; non-negative means safe.
    pub fn safe_margin(&self, x: &[f64]) -> f64 {
        self.safe_set
            .iter()
            .map(|c| c.g.eval(x))
            .fold(f64::INFINITY, f64::min)
    }
}

/// Whether dynamics are given in continuous or discrete time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Time {
    /// `ẋ = A x + B u + c`
    Continuous,
    /// `x⁺ = A x + B u + c`
    Discrete,
}

/// An affine model `A x + B u + c`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Affine {
    /// `A`, n×n.
    #[serde(with = "rows")]
    pub a: DMatrix<f64>,
    /// `B`, n×m.
    #[serde(with = "rows")]
    pub b: DMatrix<f64>,
    /// `c`, length n; zero when the spec gives none.
    pub c: Vec<f64>,
}

/// A control-affine polynomial vector field or map, `f(x) + g(x) u`: per
/// state `i`, `f_i(x) + Σ_j g_ij(x) u_j`, every polynomial in the states.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControlAffine {
    /// `f_i`, one per state.
    pub drift: Vec<Polynomial>,
    /// `g_ij`: `input[i][j]` multiplies input `j` in the equation of state `i`.
    pub input: Vec<Vec<Polynomial>>,
}

impl ControlAffine {
    /// `f(x) + g(x) u`.
    pub fn eval(&self, x: &[f64], u: &[f64]) -> Vec<f64> {
        self.drift
            .iter()
            .zip(&self.input)
            .map(|(f, g)| f.eval(x) + g.iter().zip(u).map(|(g, u)| g.eval(x) * u).sum::<f64>())
            .collect()
    }

    /// `f(x)` and `g(x)` as an affine model in `u` with no state part:
    /// `A = 0`, `B = g(x)`, `c = f(x)`. Equilibrium inputs at `x` are then
    /// found exactly as for matrix dynamics.
    pub fn frozen_at(&self, x: &[f64]) -> Affine {
        let n = self.drift.len();
        let m = self.input.first().map_or(0, Vec::len);
        Affine {
            a: DMatrix::zeros(n, n),
            b: DMatrix::from_fn(n, m, |i, j| self.input[i][j].eval(x)),
            c: self.drift.iter().map(|f| f.eval(x)).collect(),
        }
    }

    /// The part of degree ≤ 1 in the states about the origin.
    pub fn affine_part(&self) -> Affine {
        let n = self.drift.len();
        let m = self.input.first().map_or(0, Vec::len);
        let zero = vec![0.0; n];
        Affine {
            a: DMatrix::from_fn(n, n, |i, j| self.drift[i].derivative(j).eval(&zero)),
            b: DMatrix::from_fn(n, m, |i, j| self.input[i][j].eval(&zero)),
            c: self.drift.iter().map(|f| f.eval(&zero)).collect(),
        }
    }

    /// The largest total degree of any `f_i` or `g_ij`.
    pub fn degree(&self) -> u32 {
        self.drift
            .iter()
            .chain(self.input.iter().flatten())
            .map(Polynomial::degree)
            .max()
            .unwrap_or(0)
    }
}

/// Polynomial dynamics as written and as the discrete-time map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolynomialDynamics {
    /// The right sides as written: `ẋ` in continuous time, `x⁺` in
    /// discrete time.
    pub written: ControlAffine,
    /// The discrete-time map `x⁺ = f_d(x) + g_d(x) u` that synthesis
    /// certifies and the controller plans with. Explicit Euler,
    /// `f_d = x + dt·f`, `g_d = dt·g`, for continuous time; the written
    /// map for discrete time.
    pub discrete: ControlAffine,
}

/// The dynamics as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dynamics {
    /// Continuous or discrete time.
    pub time: Time,
    /// The matrices; for polynomial dynamics, the part of degree ≤ 1 about
    /// the origin (the whole field is [`Problem::polynomial`]).
    #[serde(flatten)]
    pub model: Affine,
}

/// A discretization method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Exact zero-order hold through the matrix exponential.
    Zoh,
    /// Forward Euler, `A_d = I + dt A`.
    Euler,
    /// The spec's dynamics are already in discrete time.
    None,
}

/// How the model reaches discrete time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Discretization {
    /// The method.
    pub method: Method,
    /// The sample time in seconds; for discrete-time dynamics it is optional
    /// and only labels time axes.
    pub dt: Option<f64>,
    /// The plant the certificate covers: the discrete-time model (the
    /// default), or the continuous-time field with the input held over each
    /// sample (`plant = continuous`, docs/robust.md). Absent from the JSON
    /// for the model.
    #[serde(default, skip_serializing_if = "Plant::is_model")]
    pub plant: Plant,
}

/// Which plant the guarantee is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Plant {
    /// The discrete-time model `x⁺ = f_d(x, u)` (plus the declared
    /// disturbance).
    #[default]
    Model,
    /// The continuous-time field `ẋ = f(x) + g(x)u` with `u` held over each
    /// sample: the compiler adds its proven sampling gap to the disturbance
    /// and keeps the state safe between samples too.
    Continuous,
}

impl Plant {
    /// Whether this is the default, the model.
    pub fn is_model(&self) -> bool {
        *self == Plant::Model
    }
}

/// What shape a safe-set constraint has, which decides how synthesis
/// certifies containment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConstraintKind {
    /// Degree 1: a halfspace.
    Halfspace,
    /// Degree 2.
    Quadratic,
    /// Degree 3 or 4.
    Polynomial,
}

/// One safe-set constraint `g(x) >= 0`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SafeConstraint {
    /// The constraint as written in the spec.
    pub source: String,
    /// 1-based line of the spec it comes from.
    pub line: usize,
    /// `g`, a polynomial in the states, normalized so that safe means `g >= 0`.
    pub g: Polynomial,
    /// Total degree of `g`.
    pub degree: u32,
    /// Its shape.
    pub kind: ConstraintKind,
}

/// Bounds of one input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputBound {
    /// The input's name.
    pub input: String,
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

/// A polytopic input constraint `coeffs · u <= upper`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputRow {
    /// The constraint as written.
    pub source: String,
    /// One coefficient per input.
    pub coeffs: Vec<f64>,
    /// The right-hand side.
    pub upper: f64,
}

/// The box `W = {w : lower ≤ w ≤ upper}` of the additive disturbance, one
/// entry per state (zero on both sides for a state the spec does not
/// name). The guarantees use its symmetric hull `|w_i| ≤ half_width()[i]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Disturbance {
    /// Lower bound per state.
    pub lower: Vec<f64>,
    /// Upper bound per state.
    pub upper: Vec<f64>,
}

impl Disturbance {
    /// `max(|lower_i|, |upper_i|)` per state: the half-widths of the
    /// symmetric box that the tube and the robust sets are computed for.
    pub fn half_width(&self) -> Vec<f64> {
        self.lower
            .iter()
            .zip(&self.upper)
            .map(|(l, u)| l.abs().max(u.abs()))
            .collect()
    }
}

/// Which bound an equilibrium input sits on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// `u = lower`
    Lower,
    /// `u = upper`
    Upper,
}

/// An input of an equilibrium that sits exactly on one of its bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActiveBound {
    /// The input's index.
    pub input: usize,
    /// Which bound.
    pub side: Side,
}

/// A fixed point `x̄` with its equilibrium input `ū`:
/// `x̄ = A_d x̄ + B_d ū + c_d`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FixedPoint {
    /// Its name in the spec.
    pub name: String,
    /// `x̄`.
    pub state: Vec<f64>,
    /// `ū`, the least-norm input that makes `x̄` an equilibrium.
    pub input: Vec<f64>,
    /// `‖A_d x̄ + B_d ū + c_d − x̄‖∞` after solving for `ū`.
    pub residual: f64,
    /// Inputs of `ū` that sit on a bound.
    pub active_bounds: Vec<ActiveBound>,
    /// `min_i g_i(x̄)`, how far inside the safe set it is (positive).
    pub safe_margin: f64,
    /// Whether it was placed by an `auto` entry (docs/routing.md) rather
    /// than named in the spec: synthesis may then drop it, with a reason,
    /// instead of failing the build. Absent in the JSON when `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub auto: bool,
}

/// A controller mode to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The MPCBF controller, paper eq. 9.
    Controller,
    /// The MPCBF safety filter, paper eq. 10.
    Filter,
}

/// Cost weights; every matrix is symmetric positive semidefinite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Weights {
    /// `Q` on the state error `x − goal`, n×n.
    #[serde(with = "rows")]
    pub state: DMatrix<f64>,
    /// `R` on `u − u_goal`, m×m.
    #[serde(with = "rows")]
    pub input: DMatrix<f64>,
    /// `S` on the input rate `Δu_i = u_i − u_{i−1}`, m×m.
    #[serde(with = "rows")]
    pub rate: DMatrix<f64>,
    /// `P` on the terminal error `x_N − goal`, n×n.
    #[serde(with = "rows")]
    pub terminal: DMatrix<f64>,
}

/// The predictive controller's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mpc {
    /// Horizon `N`.
    pub horizon: usize,
    /// The goal state.
    pub goal: Vec<f64>,
    /// The goal's equilibrium input `u_goal`.
    pub goal_input: Vec<f64>,
    /// The fixed point the goal was named after, if any.
    pub goal_fixed_point: Option<String>,
    /// The fixed points a controller may be sent to at run time
    /// (`goals = [a, b]` or `goals = all`), the goal's first; empty (and
    /// absent in the JSON) when only `goal` is.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub goals: Vec<String>,
    /// How close to a goal counts as arrived: the radius, in the Euclidean
    /// norm of the states, of the ball the arrival bounds end in
    /// (docs/routing.md, "Arrival"). `goal_tolerance`, default
    /// [`DEFAULT_GOAL_TOLERANCE`] (absent in the JSON then).
    #[serde(
        default = "default_goal_tolerance",
        skip_serializing_if = "is_default_goal_tolerance"
    )]
    pub goal_tolerance: f64,
    /// The stage and terminal weights.
    pub weights: Weights,
    /// The modes to build, sorted.
    pub modes: Vec<Mode>,
}

/// [`Mpc::goal_tolerance`] when the spec gives none; the lab's `goal_tol`
/// defaults to the same, so that by default the bound and the lab's
/// `goal_reached_at` mean the same ball.
pub const DEFAULT_GOAL_TOLERANCE: f64 = 0.05;

fn default_goal_tolerance() -> f64 {
    DEFAULT_GOAL_TOLERANCE
}

fn is_default_goal_tolerance(v: &f64) -> bool {
    *v == DEFAULT_GOAL_TOLERANCE
}

/// A closed-loop run for the CLI to simulate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// Its name.
    pub name: String,
    /// Start state.
    pub x0: Vec<f64>,
    /// Number of control steps.
    pub steps: usize,
    /// Which mode it exercises.
    pub mode: Mode,
    /// The reference input a filter scenario filters, constant over time.
    pub reference_input: Option<Vec<f64>>,
    /// Goal switches: from each step on, the named goal (one of
    /// [`Mpc::goals`]). Empty (and absent in the JSON): the spec's goal
    /// throughout.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub goals: Vec<(usize, String)>,
    /// A reference trajectory the controller's stage costs track instead
    /// of the goal. Absent in the JSON when there is none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<Reference>,
}

/// A scenario's reference trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reference {
    /// The first two states trace a circle of `radius` about `center`,
    /// counterclockwise from angle 0, once every `period` (seconds with a
    /// sample time, else steps); the other states are 0 and the inputs the
    /// goal's.
    Circle {
        /// The radius.
        radius: f64,
        /// The time of one turn.
        period: f64,
        /// The center in the first two states (default the origin).
        center: [f64; 2],
    },
    /// States (and optionally inputs) step by step, as
    /// `mpcbf-gen simulate --reference FILE.csv` reads them; past the last
    /// row the last holds. Never written in a spec.
    Samples {
        /// Per step, the reference state.
        states: Vec<Vec<f64>>,
        /// Per step, the reference input (empty: the goal's).
        inputs: Vec<Vec<f64>>,
    },
}

/// Serde for nalgebra matrices as a list of rows, which is what people
/// reading the JSON expect (nalgebra's own format is column-major).
pub mod rows {
    use nalgebra::DMatrix;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// Writes the matrix as `[[row 0], [row 1], …]`.
    pub fn serialize<S: Serializer>(m: &DMatrix<f64>, s: S) -> Result<S::Ok, S::Error> {
        let rows: Vec<Vec<f64>> = m.row_iter().map(|r| r.iter().copied().collect()).collect();
        rows.serialize(s)
    }

    /// Reads `[[row 0], [row 1], …]`, rejecting ragged rows.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<DMatrix<f64>, D::Error> {
        let rows = Vec::<Vec<f64>>::deserialize(d)?;
        let ncols = rows.first().map(Vec::len).unwrap_or(0);
        if rows.iter().any(|r| r.len() != ncols) {
            return Err(serde::de::Error::custom(
                "matrix rows have different lengths",
            ));
        }
        Ok(DMatrix::from_fn(rows.len(), ncols, |i, j| rows[i][j]))
    }
}

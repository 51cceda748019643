//! The interpreted model: the runtime's `Model` over the lowered data of a
//! spec ([`mpcbf_codegen::lower`]), for the CLI, simulations and tests.
//! Generated crates implement the same trait with constants emitted from
//! the same lowered data; equivalence tests hold the two together.

use mpcbf_codegen::certificate::{Certificate, Verified};
use mpcbf_codegen::lower::{Lowered, lower};
use mpcbf_dsl::Problem;
use mpcbf_runtime::{Cost, Dims, Model, SafeKind, TerminalSet};

/// A `Model` backed by heap data.
#[derive(Debug, Clone)]
pub struct Interpreted {
    dims: Dims,
    lowered: Lowered,
    /// What [`Model::terminal`] answers for an index out of range, as
    /// generated code does: NaN of the right sizes, which every check
    /// rejects (center, input, `P`, `K`).
    no_set: [Vec<f64>; 4],
}

impl Interpreted {
    /// Builds the model from a problem and its verified certificate.
    ///
    /// # Panics
    ///
    /// For polynomial dynamics, which the runtime does not plan with yet
    /// ([`mpcbf_codegen::lower::LowerError`]); front doors check
    /// [`Interpreted::supports`] first and report it.
    pub fn new(p: &Problem, cert: &Verified<Certificate>) -> Self {
        match lower(p, cert) {
            Ok(lowered) => Self::from_lowered(lowered),
            Err(e) => panic!("{e}"),
        }
    }

    /// Whether the model can be built for this problem, and why not.
    pub fn supports(p: &Problem) -> Result<(), mpcbf_codegen::lower::LowerError> {
        match p.polynomial {
            None => Ok(()),
            Some(_) => Err(mpcbf_codegen::lower::LowerError::PolynomialDynamics(
                p.name.clone(),
            )),
        }
    }

    /// The model of already lowered data.
    pub fn from_lowered(lowered: Lowered) -> Self {
        let Dims { nx, nu, .. } = lowered.dims;
        let nan = |len: usize| vec![f64::NAN; len];
        Interpreted {
            dims: lowered.dims,
            no_set: [nan(nx), nan(nu), nan(nx * nx), nan(nu * nx)],
            lowered,
        }
    }

    /// The same model planning over another horizon (the baselines of
    /// [`crate::run`]).
    pub fn with_horizon(mut self, horizon: usize) -> Self {
        self.dims.horizon = horizon;
        self
    }
}

impl Model for Interpreted {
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

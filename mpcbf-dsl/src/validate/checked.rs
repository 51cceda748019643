//! What the dynamics sub-pass gives every later one: the checked dynamics,
//! their discretization, and the discrete-time model (the affine one, and
//! for polynomial dynamics the map).

use crate::problem::{Affine, Discretization, Dynamics, PolynomialDynamics};

/// Dynamics that passed validation, discretized.
pub(crate) struct Checked {
    pub dynamics: Dynamics,
    pub discretization: Discretization,
    pub discrete: Affine,
    pub polynomial: Option<PolynomialDynamics>,
}

impl Checked {
    /// The discrete-time model as an affine map in the input at the state
    /// `x`: the model itself for matrix dynamics, `B = g_d(x)` and
    /// `c = f_d(x)` (with `A = 0`) for polynomial ones. Equilibrium inputs
    /// are solved on it.
    pub fn at(&self, x: &[f64]) -> Affine {
        match &self.polynomial {
            None => self.discrete.clone(),
            Some(p) => p.discrete.frozen_at(x),
        }
    }
}

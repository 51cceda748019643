//! The closed-form input checks of a linear law `ū + Kδ`: over the set,
//! and (with a tube) over the set widened by the tube's terminal
//! generators against the bounds tightened by `T_{N−1}`.

use mpcbf_dsl::Problem;
use nalgebra::{DMatrix, DVector};

use super::{Condition, Failure, MIN_MARGIN};
use crate::certificate::CertifiedSet;
use crate::tube::{self, Tube};

/// A failure of `set` with its condition and margin.
pub(super) fn failure_of(set: &CertifiedSet) -> impl Fn(Condition, Option<f64>) -> Failure + '_ {
    |condition, margin| Failure {
        fixed_point: set.fixed_point.clone(),
        condition,
        margin,
    }
}

/// Condition 4 of docs/robust.md: the linear law `ū + Kδ` over the set
/// widened by the tube's terminal generators stays within every input
/// bound and row tightened by `T_{N−1}`. The margins per input and per
/// row; failures are appended.
pub(super) fn terminal_inputs(
    problem: &Problem,
    t: &Tube,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
    failures: &mut Vec<Failure>,
) -> (Vec<f64>, Vec<f64>) {
    let fail = failure_of(set);
    let ubar = DVector::from_column_slice(&set.input);
    let last = t.horizon() - 1;
    let mut terminal_inputs = Vec::with_capacity(problem.m());
    for (i, b) in problem.input_bounds.iter().enumerate() {
        let room = (b.upper - set.input[i]).min(set.input[i] - b.lower) - t.inputs[last][i];
        let row = set.k.row(i).transpose();
        let spread = (row.transpose() * x * &row)[(0, 0)].max(0.0).sqrt();
        let margin = room - spread - tube::support(&row, &t.terminal);
        let exact = room == 0.0 && row.iter().all(|v| *v == 0.0);
        if !(margin > MIN_MARGIN || exact) {
            failures.push(fail(Condition::InputTube(b.input.clone()), Some(margin)));
        }
        terminal_inputs.push(margin);
    }
    let mut terminal_rows = Vec::with_capacity(problem.input_rows.len());
    for (ri, row) in problem.input_rows.iter().enumerate() {
        let a = DVector::from_column_slice(&row.coeffs);
        let room = row.upper - a.dot(&ubar) - t.rows[last][ri];
        let ak = set.k.transpose() * &a;
        let spread = (ak.transpose() * x * &ak)[(0, 0)].max(0.0).sqrt();
        let margin = room - spread - tube::support(&ak, &t.terminal);
        let exact = room == 0.0 && ak.iter().all(|v| *v == 0.0);
        if !(margin > MIN_MARGIN || exact) {
            failures.push(fail(
                Condition::InputRowTube(row.source.clone()),
                Some(margin),
            ));
        }
        terminal_rows.push(margin);
    }
    (terminal_inputs, terminal_rows)
}

/// The closed-form input check of a linear law `ū + Kδ`: over the
/// ellipsoid, input `i` ranges over `ū_i ± sqrt(K_i X K_iᵀ)`. Returns the
/// margins per input and per polytopic row; failures are appended.
pub(super) fn linear_inputs(
    problem: &Problem,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
    failures: &mut Vec<Failure>,
) -> (Vec<f64>, Vec<f64>) {
    let fail = failure_of(set);
    let ubar = DVector::from_column_slice(&set.input);
    let mut inputs = Vec::with_capacity(problem.m());
    for (i, b) in problem.input_bounds.iter().enumerate() {
        let room = (b.upper - set.input[i]).min(set.input[i] - b.lower);
        let row = set.k.row(i);
        let spread = (row * x * row.transpose())[(0, 0)].max(0.0).sqrt();
        let margin = room - spread;
        // An equilibrium on its bound leaves no room: the feedback on that
        // input must be exactly zero, and then the bound holds exactly.
        let exact = room == 0.0 && row.iter().all(|v| *v == 0.0);
        if !(margin > MIN_MARGIN || exact) {
            let what = if room == 0.0 {
                Condition::InputOnBound(b.input.clone())
            } else {
                Condition::InputBound(b.input.clone())
            };
            failures.push(fail(what, Some(margin)));
        }
        inputs.push(margin);
    }
    let mut input_rows = Vec::with_capacity(problem.input_rows.len());
    for row in &problem.input_rows {
        let a = DVector::from_column_slice(&row.coeffs);
        let room = row.upper - a.dot(&ubar);
        let ak = a.transpose() * &set.k;
        let spread = (&ak * x * ak.transpose())[(0, 0)].max(0.0).sqrt();
        let margin = room - spread;
        let exact = room == 0.0 && ak.iter().all(|v| *v == 0.0);
        if !(margin > MIN_MARGIN || exact) {
            failures.push(fail(Condition::InputRow(row.source.clone()), Some(margin)));
        }
        input_rows.push(margin);
    }
    (inputs, input_rows)
}

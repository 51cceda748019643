//! The closed-form input checks of a linear law `ū + Kδ`: over the set,
//! and (with a tube) over the set widened by the tube's terminal
//! generators against the bounds tightened by `T_{N−1}`.

use mpcbf_dsl::Problem;
use nalgebra::{DMatrix, DVector};

use super::{Condition, Failure, MIN_MARGIN};
use crate::certify::certificate::CertifiedSet;
use crate::certify::tube::{self, Tube};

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
    let last = t.horizon() - 1;
    let slack = t.terminal_box();
    let spread = |c: &DVector<f64>| tube::support(c, &t.terminal) + tube::support(c, &slack);
    let widen = Widen {
        input: &|i, row| (t.inputs[last][i], spread(row)),
        row: &|r, ak| (t.rows[last][r], spread(ak)),
    };
    margins(
        problem,
        set,
        x,
        &widen,
        failures,
        |b, _| Condition::InputTube(b),
        Condition::InputRowTube,
    )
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
    let widen = Widen {
        input: &|_, _| (0.0, 0.0),
        row: &|_, _| (0.0, 0.0),
    };
    // An equilibrium on its bound leaves no room: the feedback on that
    // input must be exactly zero, and then the bound holds exactly.
    let input = |b, room: f64| {
        if room == 0.0 {
            Condition::InputOnBound(b)
        } else {
            Condition::InputBound(b)
        }
    };
    margins(
        problem,
        set,
        x,
        &widen,
        failures,
        input,
        Condition::InputRow,
    )
}

/// What a check takes off each bound beyond the ellipsoid's spread: per
/// input `i` (with `Kᵢᵀ`) and per row `r` (with `Kᵀa_r`), the tightening
/// taken off the room and the extra support subtracted from the margin.
struct Widen<'a> {
    input: Tightening<'a>,
    row: Tightening<'a>,
}

/// `(index, direction) ↦ (tightening, extra support)`.
type Tightening<'a> = &'a dyn Fn(usize, &DVector<f64>) -> (f64, f64);

/// The margins of `ū + Kδ` over `δᵀX⁻¹δ ≤ 1` against every input bound
/// and row, each `room − tightening − sqrt(cᵀXc) − extra`, with `c` the
/// bound's direction through `K`. A margin fails below `MIN_MARGIN`,
/// unless the room is exactly 0 and the law does not move that input
/// (then the bound holds exactly); the failure's condition comes from
/// `input` (with the room) or `row`.
fn margins(
    problem: &Problem,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
    widen: &Widen<'_>,
    failures: &mut Vec<Failure>,
    input: impl Fn(String, f64) -> Condition,
    row: impl Fn(String) -> Condition,
) -> (Vec<f64>, Vec<f64>) {
    let fail = failure_of(set);
    let ubar = DVector::from_column_slice(&set.input);
    let mut inputs = Vec::with_capacity(problem.m());
    for (i, b) in problem.input_bounds.iter().enumerate() {
        let k = set.k.row(i).transpose();
        let (tight, extra) = (widen.input)(i, &k);
        let room = (b.upper - set.input[i]).min(set.input[i] - b.lower) - tight;
        let spread = (k.transpose() * x * &k)[(0, 0)].max(0.0).sqrt();
        let margin = room - spread - extra;
        let exact = room == 0.0 && k.iter().all(|v| *v == 0.0);
        if !(margin > MIN_MARGIN || exact) {
            failures.push(fail(input(b.input.clone(), room), Some(margin)));
        }
        inputs.push(margin);
    }
    let mut rows = Vec::with_capacity(problem.input_rows.len());
    for (r, ir) in problem.input_rows.iter().enumerate() {
        let a = DVector::from_column_slice(&ir.coeffs);
        let ak = set.k.transpose() * &a;
        let (tight, extra) = (widen.row)(r, &ak);
        let room = ir.upper - a.dot(&ubar) - tight;
        let spread = (ak.transpose() * x * &ak)[(0, 0)].max(0.0).sqrt();
        let margin = room - spread - extra;
        let exact = room == 0.0 && ak.iter().all(|v| *v == 0.0);
        if !(margin > MIN_MARGIN || exact) {
            failures.push(fail(row(ir.source.clone()), Some(margin)));
        }
        rows.push(margin);
    }
    (inputs, rows)
}

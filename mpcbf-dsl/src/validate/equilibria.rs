//! Equilibria, shared by named and `auto` fixed points and by the goal:
//! the equilibrium input of a point, checked against the input
//! constraints, a point's margin in the safe set and the tolerance that
//! counts as its boundary, and the states that parametrize the equilibrium
//! manifold.

use nalgebra::{DMatrix, DVector};

use crate::diag::{Code, Diagnostic, Span};
use crate::linalg;
use crate::problem::{ActiveBound, InputRow, SafeConstraint, Side};

use super::Names;
use super::checked::Checked;
use super::sets::Bounds;

/// Relative tolerance on the equilibrium residual. Solving `B ū = x̄ − A x̄`
/// by SVD leaves a residual near machine precision times the size of the
/// terms that cancel; anything much larger means there is no solution.
pub const EQUILIBRIUM_RTOL: f64 = 1e-9;

/// An equilibrium input within this relative distance of a bound is taken to
/// sit exactly on it (linear2d's outer points have ū = ±1 up to rounding).
pub const BOUND_SNAP_RTOL: f64 = 1e-9;

/// The equilibrium input of `x`, checked against the input constraints.
/// Errors name `what` ("fixed point `upper`", "the goal").
pub(crate) fn equilibrium(
    d: &Checked,
    bounds: &Bounds,
    names: &Names,
    x: &[f64],
    span: Span,
    what: &str,
    code: Code,
) -> Result<(Vec<f64>, f64, Vec<ActiveBound>), Diagnostic> {
    let fail = |msg: String, label: String| Diagnostic::new(code, msg, span, label);
    let model = d.at(x);
    let Some((mut u, residual)) = linalg::equilibrium_input(&model, x) else {
        return Err(fail(
            format!("the equilibrium input of {what} could not be computed"),
            "numerically singular".into(),
        ));
    };
    let scale = linalg::residual_scale(&model, x, &u);
    if residual > EQUILIBRIUM_RTOL * scale + 1e-14 {
        let (label, hint) = match d.polynomial {
            None => (
                format!("residual ‖A x̄ + B ū + c − x̄‖∞ = {residual:.3e}"),
                "a fixed point needs x̄ = A_d x̄ + B_d ū + c_d for some ū; for continuous dynamics that is A x̄ + B ū + c = 0",
            ),
            Some(_) => (
                format!("residual ‖f_d(x̄) + g_d(x̄) ū − x̄‖∞ = {residual:.3e}"),
                "a fixed point needs x̄ = f_d(x̄) + g_d(x̄) ū for some ū; for continuous dynamics that is f(x̄) + g(x̄) ū = 0",
            ),
        };
        return Err(fail(
            format!("{what} is not an equilibrium of the discretized model for any input"),
            label,
        )
        .hint(hint));
    }
    let mut active = Vec::new();
    for (i, b) in bounds.bounds.iter().enumerate() {
        let tol = BOUND_SNAP_RTOL * b.lower.abs().max(b.upper.abs()).max(1.0);
        if (u[i] - b.lower).abs() <= tol {
            u[i] = b.lower;
            active.push(ActiveBound {
                input: i,
                side: Side::Lower,
            });
        } else if (u[i] - b.upper).abs() <= tol {
            u[i] = b.upper;
            active.push(ActiveBound {
                input: i,
                side: Side::Upper,
            });
        } else if u[i] < b.lower || u[i] > b.upper {
            return Err(fail(
                format!(
                    "{what} needs the input {} = {}, outside its bounds [{}, {}]",
                    names.inputs[i], u[i], b.lower, b.upper
                ),
                "not an equilibrium for any admissible input".into(),
            )
            .hint("move the point, or widen the input bounds"));
        }
    }
    for row in &bounds.rows {
        if row_value(row, &u) > row.upper + BOUND_SNAP_RTOL * row.upper.abs().max(1.0) {
            return Err(fail(
                format!("{what} needs an input that violates `{}`", row.source),
                format!("ū = {u:?}"),
            ));
        }
    }
    Ok((u, residual, active))
}

fn row_value(row: &InputRow, u: &[f64]) -> f64 {
    row.coeffs.iter().zip(u).map(|(a, b)| a * b).sum()
}

/// `min_i g_i(x)` and the index of the constraint that attains it.
pub(crate) fn margin(safe: &[SafeConstraint], x: &[f64]) -> (f64, usize) {
    safe.iter()
        .enumerate()
        .map(|(i, c)| (c.g.eval(x), i))
        .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a })
}

/// How close to zero a constraint value must be to count as on the
/// boundary: rounding in the expanded polynomial is relative to the size of
/// its terms at `x`, not to the (cancelled) value.
pub(crate) fn boundary_tolerance(g: &crate::poly::Polynomial, x: &[f64]) -> f64 {
    1e-9 * g
        .terms()
        .map(|(mono, c)| (c * mono.eval(x)).abs())
        .sum::<f64>()
}

/// The states that parametrize the span of `basis`'s columns: Gram–Schmidt
/// on its rows with the largest remaining row as the next pivot (ties, to
/// a relative 1e-9, to the first state), returned in state order. The
/// manifold then extends most along the free states, so a grid spaced `s`
/// over them has neighbours about `s` apart on it, not steeply further;
/// the choice is deterministic.
pub(crate) fn pivots(basis: &DMatrix<f64>) -> Vec<usize> {
    let (n, k) = basis.shape();
    let mut rows: Vec<DVector<f64>> = (0..n).map(|i| basis.row(i).transpose()).collect();
    let mut free: Vec<usize> = Vec::new();
    for _ in 0..k {
        let norm = |i: usize| {
            if free.contains(&i) {
                0.0
            } else {
                rows[i].norm()
            }
        };
        let most = (0..n).map(norm).fold(0.0f64, f64::max);
        let independent = most > 1e-8;
        if !independent {
            break;
        }
        let Some(i) = (0..n).find(|&i| norm(i) >= most * (1.0 - 1e-9)) else {
            break;
        };
        let q = rows[i].normalize();
        for v in &mut rows {
            let c = v.dot(&q);
            *v -= &q * c;
        }
        free.push(i);
    }
    free.sort_unstable();
    free
}

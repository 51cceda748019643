//! Reading values of a given shape (number, vector, matrix, weight) with the
//! right diagnostic when the shape or a dimension is wrong.

use nalgebra::DMatrix;

use crate::ast::{Value, ValueKind};
use crate::diag::{Code, Diagnostic};
use crate::expr::Scope;

use super::Ctx;

fn shape_name(v: &Value) -> &'static str {
    match v.kind {
        ValueKind::Expr(_) => "a number",
        ValueKind::Vector(_) => "a vector",
        ValueKind::Matrix(_) => "a matrix",
        ValueKind::Diag(_) => "a diagonal matrix",
    }
}

/// A number.
pub fn number(cx: &mut Ctx<'_>, scope: &Scope, v: &Value, what: &str) -> Option<f64> {
    match &v.kind {
        ValueKind::Expr(e) => cx.ok(scope.number(e)),
        _ => {
            cx.error(Diagnostic::new(
                Code::WrongShape,
                format!("{what} must be a number, not {}", shape_name(v)),
                v.span,
                "expected a number",
            ));
            None
        }
    }
}

/// A whole number in `[lo, hi]`.
pub fn count(cx: &mut Ctx<'_>, scope: &Scope, v: &Value, what: &str) -> Option<f64> {
    let x = number(cx, scope, v, what)?;
    if x.fract() != 0.0 || x < 0.0 {
        cx.error(Diagnostic::new(
            Code::WrongShape,
            format!("{what} must be a whole number, got {x}"),
            v.span,
            "not a whole number",
        ));
        return None;
    }
    Some(x)
}

/// A vector of exactly `len` numbers.
pub fn vector(
    cx: &mut Ctx<'_>,
    scope: &Scope,
    v: &Value,
    len: usize,
    what: &str,
    names: &[String],
) -> Option<Vec<f64>> {
    let items = match &v.kind {
        ValueKind::Vector(items) => items,
        // A one-element vector may be written as a plain number.
        ValueKind::Expr(e) if len == 1 => return cx.ok(scope.number(e)).map(|x| vec![x]),
        ValueKind::Matrix(rows) if rows.iter().all(|(r, _)| r.len() == 1) && rows.len() == len => {
            return rows
                .iter()
                .map(|(r, _)| cx.ok(scope.number(&r[0])))
                .collect();
        }
        _ => {
            cx.error(
                Diagnostic::new(
                    Code::WrongShape,
                    format!(
                        "{what} must be a vector of {len} numbers, not {}",
                        shape_name(v)
                    ),
                    v.span,
                    "expected a vector",
                )
                .hint(format!("write it as `[{}]`", placeholders(names))),
            );
            return None;
        }
    };
    if items.len() != len {
        cx.error(
            Diagnostic::new(
                Code::Dimension,
                format!(
                    "{what} has {} entries, but there are {len} ({})",
                    items.len(),
                    names.join(", ")
                ),
                v.span,
                format!("expected {len} entries"),
            )
            .hint(format!(
                "one entry per name, in order: [{}]",
                placeholders(names)
            )),
        );
        return None;
    }
    let vals: Vec<Option<f64>> = items.iter().map(|e| cx.ok(scope.number(e))).collect();
    vals.into_iter().collect()
}

fn placeholders(names: &[String]) -> String {
    names
        .iter()
        .map(|n| format!("{n}…"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A matrix of exactly `rows × cols`.
pub fn matrix(
    cx: &mut Ctx<'_>,
    scope: &Scope,
    v: &Value,
    rows: usize,
    cols: usize,
    what: &str,
    hint: &str,
) -> Option<DMatrix<f64>> {
    let data = match &v.kind {
        ValueKind::Matrix(data) => data,
        // A single row or column may be written as a vector when its
        // orientation is unambiguous.
        ValueKind::Vector(items) if rows == 1 && items.len() == cols => {
            let vals: Option<Vec<f64>> = items.iter().map(|e| cx.ok(scope.number(e))).collect();
            return vals.map(|v| DMatrix::from_row_slice(1, cols, &v));
        }
        ValueKind::Expr(e) if rows == 1 && cols == 1 => {
            return cx
                .ok(scope.number(e))
                .map(|x| DMatrix::from_element(1, 1, x));
        }
        ValueKind::Diag(items) if rows == cols => return diag(cx, scope, v, items, rows, what),
        _ => {
            cx.error(
                Diagnostic::new(
                    Code::WrongShape,
                    format!(
                        "{what} must be a {rows}×{cols} matrix, not {}",
                        shape_name(v)
                    ),
                    v.span,
                    "expected a matrix",
                )
                .hint(hint.to_string()),
            );
            return None;
        }
    };
    let ncols0 = data.first().map(|(r, _)| r.len()).unwrap_or(0);
    let mut ok = true;
    for (row, span) in data.iter().skip(1) {
        if row.len() != ncols0 {
            cx.error(
                Diagnostic::new(
                    Code::RaggedMatrix,
                    format!("the rows of {what} have different lengths"),
                    *span,
                    format!("this row has {} entries", row.len()),
                )
                .label(data[0].1, format!("the first row has {ncols0}")),
            );
            ok = false;
        }
    }
    if !ok {
        return None;
    }
    if data.len() != rows || ncols0 != cols {
        cx.error(
            Diagnostic::new(
                Code::Dimension,
                format!(
                    "{what} must be {rows}×{cols}, but it is {}×{ncols0}",
                    data.len()
                ),
                v.span,
                format!("{}×{ncols0}", data.len()),
            )
            .hint(hint.to_string()),
        );
        return None;
    }
    let mut m = DMatrix::zeros(rows, cols);
    let mut all = true;
    for (i, (row, _)) in data.iter().enumerate() {
        for (j, e) in row.iter().enumerate() {
            match cx.ok(scope.number(e)) {
                Some(x) => m[(i, j)] = x,
                None => all = false,
            }
        }
    }
    all.then_some(m)
}

fn diag(
    cx: &mut Ctx<'_>,
    scope: &Scope,
    v: &Value,
    items: &[crate::ast::Expr],
    n: usize,
    what: &str,
) -> Option<DMatrix<f64>> {
    if items.len() != n {
        cx.error(Diagnostic::new(
            Code::Dimension,
            format!(
                "{what} must be {n}×{n}, but `diag` has {} entries",
                items.len()
            ),
            v.span,
            format!("expected {n} entries"),
        ));
        return None;
    }
    let vals: Option<Vec<f64>> = items.iter().map(|e| cx.ok(scope.number(e))).collect();
    vals.map(|d| DMatrix::from_diagonal(&nalgebra::DVector::from_vec(d)))
}

/// The largest entry of a cost weight. Only the ratios of weights matter
/// to the controller, and the online solver's tolerances are relative to
/// the cost's scale: beyond this, small weights drown in rounding and the
/// controller degrades without a sign.
pub const MAX_WEIGHT: f64 = 1e8;

/// A cost weight: a number `s` (meaning `s·I`), `diag(…)` or a full matrix.
pub fn weight(
    cx: &mut Ctx<'_>,
    scope: &Scope,
    v: &Value,
    n: usize,
    what: &str,
) -> Option<DMatrix<f64>> {
    let hint = format!(
        "write a number for a multiple of the identity, `diag(…)` with {n} entries, or a {n}×{n} matrix"
    );
    let w = match &v.kind {
        ValueKind::Expr(e) => DMatrix::identity(n, n) * cx.ok(scope.number(e))?,
        _ => matrix(cx, scope, v, n, n, what, &hint)?,
    };
    // Entries are finite here (non-finite numbers are refused where they are read).
    if w.amax() > MAX_WEIGHT {
        cx.error(
            Diagnostic::new(
                Code::Weight,
                format!(
                    "{what} has an entry of {:.3e}, above the limit {MAX_WEIGHT:.0e}",
                    w.amax()
                ),
                v.span,
                "too large",
            )
            .hint(
                "only ratios of weights matter; scale them all down (the solver's tolerances are \
                 relative to the cost, and weights beyond 1e8 drown them)",
            ),
        );
        return None;
    }
    if !crate::linalg::is_symmetric(&w) {
        cx.error(
            Diagnostic::new(
                Code::Weight,
                format!("{what} is not symmetric"),
                v.span,
                "W ≠ Wᵀ",
            )
            .hint("a quadratic cost xᵀWx only sees the symmetric part of W; write (W + Wᵀ)/2"),
        );
        return None;
    }
    let min = crate::linalg::min_eigenvalue(&w);
    let scale = w.amax().max(1.0);
    match min {
        Some(l) if l >= -1e-12 * scale => Some(w),
        Some(l) => {
            let negative_diag = (0..n).any(|i| w[(i, i)] < 0.0);
            let msg = if negative_diag {
                format!("{what} has a negative weight")
            } else {
                format!("{what} is not positive semidefinite (smallest eigenvalue {l:.3e})")
            };
            cx.error(
                Diagnostic::new(Code::Weight, msg, v.span, "not positive semidefinite")
                    .hint("cost weights must be positive semidefinite so the cost is convex"),
            );
            None
        }
        None => {
            cx.error(Diagnostic::new(
                Code::Weight,
                format!("the eigenvalues of {what} could not be computed"),
                v.span,
                "here",
            ));
            None
        }
    }
}

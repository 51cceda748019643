//! Fixed points: equilibria of the discretized model for an admissible
//! input, strictly inside the safe set, each given once.

use crate::diag::{Code, Diagnostic, Span};
use crate::linalg;
use crate::model::{ActiveBound, FixedPoint, InputRow, SafeConstraint, Side};

use super::blocks::Sections;
use super::dynamics::Checked;
use super::sets::Bounds;
use super::values;
use super::{Ctx, Names};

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

pub(crate) fn fixed_points(
    cx: &mut Ctx<'_>,
    names: &Names,
    s: &Sections<'_>,
    d: &Checked,
    safe: &[SafeConstraint],
    bounds: &Bounds,
) -> Option<Vec<FixedPoint>> {
    let block = s.fixed_points?;
    let n = names.states.len();
    let scope = names.constant_scope();
    if block.entries.is_empty() {
        cx.error(
            Diagnostic::new(Code::MissingSection, "no fixed points are given", block.keyword, "empty")
                .hint("invariant sets are synthesized around fixed points; give at least one, e.g. `origin = [0, 0]`"),
        );
        return None;
    }
    let mut out: Vec<(FixedPoint, Span)> = Vec::new();
    let mut ok = true;
    let mut auto: Option<&crate::ast::Assign> = None;
    for e in &block.entries {
        let name = &e.key.name;
        // `auto = spacing(s)` places points once the named ones are known.
        if name == "auto" {
            if let Some(first) = auto {
                cx.error(
                    Diagnostic::new(
                        Code::DuplicateName,
                        "`auto` is given twice",
                        e.key.span,
                        "second definition",
                    )
                    .label(first.key.span, "first definition"),
                );
                ok = false;
            }
            auto = auto.or(Some(e));
            continue;
        }
        if let Some((_, first)) = out.iter().find(|(p, _)| &p.name == name) {
            cx.error(
                Diagnostic::new(
                    Code::DuplicateName,
                    format!("fixed point `{name}` is defined twice"),
                    e.key.span,
                    "second definition",
                )
                .label(*first, "first definition"),
            );
            ok = false;
            continue;
        }
        let Some(x) = values::vector(
            cx,
            &scope,
            &e.value,
            n,
            &format!("fixed point `{name}`"),
            &names.states,
        ) else {
            ok = false;
            continue;
        };
        if let Some((other, first)) = out.iter().find(|(p, _)| same_point(&p.state, &x)) {
            cx.error(
                Diagnostic::new(
                    Code::DuplicateFixedPoint,
                    format!("fixed point `{name}` is the same point as `{}`", other.name),
                    e.value.span,
                    "same coordinates",
                )
                .label(*first, "first given here")
                .hint("each fixed point gets its own invariant set; remove the repeat"),
            );
            ok = false;
            continue;
        }
        let (m, worst) = margin(safe, &x);
        if m <= boundary_tolerance(&safe[worst].g, &x) {
            let msg = if m < -boundary_tolerance(&safe[worst].g, &x) {
                format!("fixed point `{name}` is outside the safe set")
            } else {
                format!("fixed point `{name}` is on the boundary of the safe set")
            };
            cx.error(
                Diagnostic::new(Code::FixedPointUnsafe, msg, e.value.span, format!("violates `{}` (g = {m:.3e})", safe[worst].source))
                    .hint("an invariant set needs room around its center; move the point strictly inside the safe set"),
            );
            ok = false;
            continue;
        }
        let what = format!("fixed point `{name}`");
        match equilibrium(
            d,
            bounds,
            names,
            &x,
            e.value.span,
            &what,
            Code::NotEquilibrium,
        ) {
            Ok((input, residual, active_bounds)) => out.push((
                FixedPoint {
                    name: name.clone(),
                    state: x,
                    input,
                    residual,
                    active_bounds,
                    safe_margin: m,
                    auto: false,
                },
                e.key.span,
            )),
            Err(diag) => {
                cx.error(diag);
                ok = false;
            }
        }
    }
    if !ok {
        return None;
    }
    let mut points: Vec<FixedPoint> = out.into_iter().map(|(p, _)| p).collect();
    if let Some(e) = auto {
        let placed = super::auto::auto_points(cx, names, e, &scope, d, safe, bounds, &points)?;
        if placed.is_empty() && points.is_empty() {
            cx.error(
                Diagnostic::new(
                    Code::AutoPoints,
                    "`auto` placed no fixed point",
                    e.value.span,
                    "every grid point is outside the safe set or needs an inadmissible input",
                )
                .hint("use a smaller spacing, or name a fixed point"),
            );
            return None;
        }
        points.extend(placed);
    }
    Some(points)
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

/// Two points are the same when they agree to a relative 1e-12.
fn same_point(a: &[f64], b: &[f64]) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1.0))
}

//! Fixed points: equilibria of the discretized model for an admissible
//! input, strictly inside the safe set, each given once.

use crate::diag::{Code, Diagnostic, Span};
use crate::problem::{FixedPoint, SafeConstraint};

use super::blocks::Sections;
use super::checked::Checked;
use super::equilibria::{boundary_tolerance, equilibrium, margin};
use super::sets::Bounds;
use super::values;
use super::{Ctx, Names};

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

/// Two points are the same when they agree to a relative 1e-12.
fn same_point(a: &[f64], b: &[f64]) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1.0))
}

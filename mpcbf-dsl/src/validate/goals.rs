//! The goals a controller may be sent to at run time (`mpc.goals`), and a
//! scenario's goal switches and reference (`scenario.goals`,
//! `scenario.reference`): docs/spec-language.md, "Goals and references".

use crate::ast::{Expr, ExprKind, Ident, Value, ValueKind};
use crate::diag::{Code, Diagnostic, Span};
use crate::problem::{FixedPoint, Mode, Reference};

use crate::expr::Scope;

use super::blocks::Entries;
use super::{Ctx, values};

/// The `mpc` section's `goals` entry ([`mpc_goals`]), given the goal's
/// fixed point (`Some(None)`: the goal is a state; `None`: the goal
/// failed, and said why). Empty without the entry; `None` after an error.
pub(crate) fn goals_entry(
    cx: &mut Ctx<'_>,
    e: &Entries<'_>,
    goal: Option<Option<&str>>,
    fixed: Option<&[FixedPoint]>,
) -> Option<Vec<String>> {
    let Some(v) = e.get("goals") else {
        return Some(Vec::new());
    };
    // A goal or fixed points that failed said why; the goals cannot be
    // checked against them.
    let (goal, fixed) = (goal?, fixed?);
    let goal_span = e.get("goal").map_or(v.span, |g| g.value.span);
    mpc_goals(cx, &v.value, goal.map(|n| (n, goal_span)), goal_span, fixed)
}

/// A scenario's goal switches: from each step on, the named goal.
type Switches = Vec<(usize, String)>;

/// A scenario's goal switches and reference, checked: `None` after an
/// error (a filter scenario may have neither, since the filter follows its
/// `u_ref`).
#[allow(clippy::too_many_arguments)]
pub(crate) fn scenario_steering(
    cx: &mut Ctx<'_>,
    scope: &Scope,
    e: &Entries<'_>,
    name: &Ident,
    steps: Option<usize>,
    mode: Option<Mode>,
    goals: &[String],
    states: usize,
) -> Option<(Switches, Option<Reference>)> {
    let switches = match e.get("goals") {
        Some(v) => scenario_goals(cx, scope, &v.value, steps?, goals),
        None => Some(Vec::new()),
    };
    let reference = match e.get("reference") {
        Some(v) => scenario_reference(cx, scope, &v.value, states).map(Some),
        None => Some(None),
    };
    let (switches, reference) = (switches?, reference?);
    if mode == Some(Mode::Filter) && (!switches.is_empty() || reference.is_some()) {
        let span = e
            .get("goals")
            .or(e.get("reference"))
            .map_or(name.span, |v| v.value.span);
        cx.error(
            Diagnostic::new(
                Code::Scenario,
                format!("filter scenario `{}` has goals or a reference", name.name),
                span,
                "mode = filter",
            )
            .hint("a safety filter follows `u_ref`; goals and references steer the controller (`mode = controller`)"),
        );
        return None;
    }
    Some((switches, reference))
}

/// `goals = [a, b, c]` or `goals = all`: the fixed points a controller may
/// be switched between, the spec's `goal` first and then the others in the
/// order written (a name given twice counts once). Every entry must name a
/// fixed point, and so must `goal`, since a goal's routes and arrival
/// bounds lead to its island. `None` after an error.
pub(crate) fn mpc_goals(
    cx: &mut Ctx<'_>,
    v: &Value,
    goal: Option<(&str, Span)>,
    goal_span: Span,
    fixed: &[FixedPoint],
) -> Option<Vec<String>> {
    let known: Vec<&str> = fixed.iter().map(|f| f.name.as_str()).collect();
    let Some((goal, _)) = goal else {
        cx.error(
            Diagnostic::new(
                Code::Goals,
                "`goals` needs a `goal` that names a fixed point",
                goal_span,
                "a state, not a fixed point",
            )
            .label(v.span, "goals listed here")
            .hint(
                "the controller starts with `goal`, so name one of the fixed points there, e.g. `goal = east`",
            ),
        );
        return None;
    };
    let items: Vec<&Expr> = match &v.kind {
        ValueKind::Expr(e) if matches!(&e.kind, ExprKind::Name(n) if n == "all") => {
            let mut out = vec![goal.to_string()];
            out.extend(known.iter().filter(|&&k| k != goal).map(|k| k.to_string()));
            return Some(out);
        }
        ValueKind::Vector(items) if !items.is_empty() => items.iter().collect(),
        ValueKind::Expr(e) => vec![e],
        _ => {
            cx.error(
                Diagnostic::new(
                    Code::Goals,
                    "`goals` must list fixed points",
                    v.span,
                    "not a list of names",
                )
                .hint("`goals = [west, east]`, or `goals = all` for every fixed point"),
            );
            return None;
        }
    };
    let mut out = vec![goal.to_string()];
    let mut ok = true;
    for it in items {
        let name = match &it.kind {
            ExprKind::Name(n) => n.as_str(),
            _ => {
                cx.error(
                    Diagnostic::new(
                        Code::Goals,
                        "a goal must name a fixed point",
                        it.span,
                        "not a name",
                    )
                    .hint(format!(
                        "name one of the fixed points ({})",
                        known.join(", ")
                    )),
                );
                ok = false;
                continue;
            }
        };
        if !known.contains(&name) {
            cx.error(unknown_goal(name, it.span, &known, ""));
            ok = false;
            continue;
        }
        if !out.iter().any(|g| g == name) {
            out.push(name.to_string());
        }
    }
    ok.then_some(out)
}

/// A scenario's `goals = [[0, west], [300, east]]`: from each step on, the
/// named goal. Steps must increase and lie within the run, and every name
/// must be one of the spec's goals (`mpc.goals`, or the one `goal`).
pub(crate) fn scenario_goals(
    cx: &mut Ctx<'_>,
    scope: &Scope,
    v: &Value,
    steps: usize,
    goals: &[String],
) -> Option<Vec<(usize, String)>> {
    let rows: Vec<(&[Expr], Span)> = match &v.kind {
        ValueKind::Matrix(rows) => rows.iter().map(|(r, s)| (r.as_slice(), *s)).collect(),
        ValueKind::Vector(r) => vec![(r.as_slice(), v.span)],
        _ => Vec::new(),
    };
    let shape_hint = "`goals = [[0, west], [300, east]]`: from step 0 `west`, from step 300 `east`";
    if rows.is_empty() {
        cx.error(
            Diagnostic::new(
                Code::Scenario,
                "a scenario's `goals` must be rows `[step, goal]`",
                v.span,
                "not a list of rows",
            )
            .hint(shape_hint),
        );
        return None;
    }
    let mut out: Vec<(usize, String)> = Vec::new();
    for (row, span) in rows {
        let [at, name] = row else {
            cx.error(
                Diagnostic::new(
                    Code::Scenario,
                    "each row of `goals` is `[step, goal]`",
                    span,
                    "not two entries",
                )
                .hint(shape_hint),
            );
            return None;
        };
        let at_value = Value {
            kind: ValueKind::Expr(at.clone()),
            span: at.span,
        };
        let k = values::count(cx, scope, &at_value, "a goal's step")? as usize;
        let name = match &name.kind {
            ExprKind::Name(n) if goals.iter().any(|g| g == n) => n.clone(),
            ExprKind::Name(n) => {
                cx.error(
                    Diagnostic::new(Code::Scenario, format!("`{n}` is not one of the spec's goals"), name.span, "not a goal")
                        .hint(format!(
                            "a scenario switches between the goals of `mpc` ({}); add it to `goals` there",
                            goals.join(", ")
                        )),
                );
                return None;
            }
            _ => {
                cx.error(
                    Diagnostic::new(
                        Code::Scenario,
                        "a goal must be named",
                        name.span,
                        "not a name",
                    )
                    .hint(shape_hint),
                );
                return None;
            }
        };
        if k >= steps || out.last().is_some_and(|(last, _)| k <= *last) {
            cx.error(
                Diagnostic::new(
                    Code::Scenario,
                    format!("a goal switch at step {k} is out of order or past the run"),
                    at.span,
                    format!("steps must increase and stay below {steps}"),
                )
                .hint(shape_hint),
            );
            return None;
        }
        out.push((k, name));
    }
    Some(out)
}

/// A scenario's `reference = circle(r, period)` or `circle(r, period, cx,
/// cy)`: the first two states trace a circle of radius `r` about the
/// origin (or `(cx, cy)`), once every `period` (seconds when the spec has a
/// sample time, else steps), the others held at 0.
pub(crate) fn scenario_reference(
    cx: &mut Ctx<'_>,
    scope: &Scope,
    v: &Value,
    states: usize,
) -> Option<Reference> {
    let hint = "`reference = circle(0.5, 4)`: radius 0.5 about the origin, one turn every 4 s (`circle(0.5, 4, cx, cy)` about (cx, cy))";
    let call = match &v.kind {
        ValueKind::Expr(Expr {
            kind: ExprKind::Call(f, args),
            ..
        }) if f.name == "circle" => args,
        _ => {
            cx.error(
                Diagnostic::new(
                    Code::Scenario,
                    "unknown reference",
                    v.span,
                    "not `circle(r, period)`",
                )
                .hint(hint),
            );
            return None;
        }
    };
    if states < 2 {
        cx.error(
            Diagnostic::new(
                Code::Scenario,
                "a circle needs two states",
                v.span,
                "the spec has one",
            )
            .hint("a circular reference traces the first two states"),
        );
        return None;
    }
    let (r, period, center) = match call.as_slice() {
        [r, p] => (r, p, None),
        [r, p, cx, cy] => (r, p, Some((cx, cy))),
        _ => {
            cx.error(
                Diagnostic::new(
                    Code::Scenario,
                    "`circle` takes a radius, a period and an optional center",
                    v.span,
                    "wrong arguments",
                )
                .hint(hint),
            );
            return None;
        }
    };
    let num = |cx: &mut Ctx<'_>, e: &Expr, what: &str| {
        let value = Value {
            kind: ValueKind::Expr(e.clone()),
            span: e.span,
        };
        let x = values::number(cx, scope, &value, what)?;
        if !(x > 0.0 && x.is_finite()) {
            cx.error(
                Diagnostic::new(
                    Code::Scenario,
                    format!("{what} must be positive"),
                    e.span,
                    format!("got {x}"),
                )
                .hint(hint),
            );
            return None;
        }
        Some(x)
    };
    let radius = num(cx, r, "the circle's radius");
    let period = num(cx, period, "the circle's period");
    let center = match center {
        None => Some([0.0, 0.0]),
        Some((a, b)) => {
            let mut coord = |e: &Expr| {
                let value = Value {
                    kind: ValueKind::Expr(e.clone()),
                    span: e.span,
                };
                values::number(cx, scope, &value, "the circle's center")
            };
            match (coord(a), coord(b)) {
                (Some(a), Some(b)) => Some([a, b]),
                _ => None,
            }
        }
    };
    Some(Reference::Circle {
        radius: radius?,
        period: period?,
        center: center?,
    })
}

/// E0101 for a goal `name` that names no fixed point, with the nearest
/// name or the list of them (and `otherwise`, what else the entry takes)
/// as the hint: the one message `goal` and `goals` share.
pub(crate) fn unknown_goal(name: &str, span: Span, known: &[&str], otherwise: &str) -> Diagnostic {
    let d = Diagnostic::new(
        Code::UnknownName,
        format!("the goal `{name}` is not a fixed point"),
        span,
        "not a fixed point",
    );
    match crate::expr::closest(name, known) {
        Some(s) => d.hint(format!("did you mean `{s}`?")),
        None => d.hint(format!(
            "name one of the fixed points ({}){otherwise}",
            known.join(", ")
        )),
    }
}

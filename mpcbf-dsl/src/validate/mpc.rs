//! The predictive controller's settings and the simulation scenarios.

use nalgebra::DMatrix;

use crate::ast::{ExprKind, ValueKind};
use crate::diag::{Code, Diagnostic};
use crate::problem::{FixedPoint, Mode, Mpc, SafeConstraint, Scenario, Weights};

use super::blocks::{Entries, Sections};
use super::checked::Checked;
use super::equilibria::{equilibrium, margin};
use super::sets::Bounds;
use super::values;
use super::{Ctx, MAX_HORIZON, Names};

/// The longest scenario the CLI will simulate.
pub const MAX_SCENARIO_STEPS: usize = 1_000_000;

const MPC_KEYS: &[&str] = &[
    "horizon",
    "goal",
    "state_weight",
    "input_weight",
    "rate_weight",
    "terminal_weight",
    "modes",
    "goals",
    "goal_tolerance",
];

#[allow(clippy::too_many_arguments)]
pub(crate) fn mpc(
    cx: &mut Ctx<'_>,
    names: &Names,
    s: &Sections<'_>,
    d: Option<&Checked>,
    safe: Option<&[SafeConstraint]>,
    bounds: Option<&Bounds>,
    fixed: Option<&[FixedPoint]>,
) -> Option<Mpc> {
    let block = s.mpc?;
    let (n, m) = (names.states.len(), names.inputs.len());
    let scope = names.constant_scope();
    let e = Entries::new(cx, block, "mpc", MPC_KEYS);

    let horizon = e.require(cx, "horizon", "horizon = 10").and_then(|v| {
        let h = values::count(cx, &scope, &v.value, "the horizon")?;
        if h < 1.0 || h > MAX_HORIZON as f64 {
            cx.error(
                Diagnostic::new(Code::Horizon, format!("a horizon of {h} steps is out of range"), v.value.span, format!("must be 1 to {MAX_HORIZON}"))
                    .hint("MPCBF needs only a short horizon because the terminal sets carry safety beyond it; 10–50 is typical"),
            );
            return None;
        }
        Some(h as usize)
    });

    let goal = e.require(cx, "goal", "goal = [0, 0]").and_then(|v| {
        // The goal may name a fixed point.
        if let ValueKind::Expr(ex) = &v.value.kind
            && let ExprKind::Name(name) = &ex.kind
        {
            let Some(fixed) = fixed else {
                // The fixed points failed and said why; a goal that names one
                // cannot be checked, and saying so again would be noise.
                return None;
            };
            if let Some(fp) = fixed.iter().find(|f| &f.name == name) {
                return Some((fp.state.clone(), Some(fp.name.clone()), v.value.span));
            }
            let known: Vec<&str> = fixed.iter().map(|f| f.name.as_str()).collect();
            cx.error(super::goals::unknown_goal(
                name,
                ex.span,
                &known,
                " or give a vector",
            ));
            return None;
        }
        values::vector(cx, &scope, &v.value, n, "the goal", &names.states)
            .map(|g| (g, None, v.value.span))
    });
    // The goal is checked against the model only when the model is valid;
    // otherwise the model's own errors have been reported already.
    let model = match (d, safe, bounds) {
        (Some(d), Some(s), Some(b)) => Some((d, s, b)),
        _ => None,
    };
    let goal = goal.zip(model).and_then(|((g, fp, span), (d, safe, bounds))| {
        let (mg, worst) = margin(safe, &g);
        if mg < 0.0 {
            cx.error(
                Diagnostic::new(Code::GoalUnsafe, "the goal is outside the safe set", span, format!("violates `{}` (g = {mg:.3e})", safe[worst].source))
                    .hint("the controller can never reach an unsafe goal; move it inside the safe set"),
            );
            return None;
        }
        match equilibrium(d, bounds, names, &g, span, "the goal", Code::GoalNotEquilibrium) {
            Ok((u, _, _)) => Some((g, u, fp)),
            Err(diag) => {
                cx.error(diag.hint("the goal must be an equilibrium so the controller can stay there; pick one of the fixed points"));
                None
            }
        }
    });

    let weight = |cx: &mut Ctx<'_>, key: &str, dim: usize, default: DMatrix<f64>| match e.get(key) {
        Some(v) => values::weight(cx, &scope, &v.value, dim, &format!("`{key}`")),
        None => Some(default),
    };
    let state = weight(cx, "state_weight", n, DMatrix::identity(n, n));
    let input = weight(cx, "input_weight", m, DMatrix::zeros(m, m));
    let rate = weight(cx, "rate_weight", m, DMatrix::zeros(m, m));
    let terminal = match &state {
        Some(q) => weight(cx, "terminal_weight", n, q.clone()),
        None => None,
    };

    let goal_tolerance = match e.get("goal_tolerance") {
        None => Some(crate::problem::DEFAULT_GOAL_TOLERANCE),
        Some(v) => values::number(cx, &scope, &v.value, "the goal tolerance").and_then(|t| {
            if t > 0.0 {
                return Some(t);
            }
            cx.error(
                Diagnostic::new(
                    Code::GoalTolerance,
                    format!("a goal tolerance of {t} is not positive"),
                    v.value.span,
                    "must be above 0",
                )
                .hint("the radius of the ball around the goal that counts as arrived, in the states' own units: `goal_tolerance = 0.05`"),
            );
            None
        }),
    };
    let modes = modes(cx, &e);
    let named = goal.as_ref().map(|(_, _, fp)| fp.as_deref());
    let goals = super::goals::goals_entry(cx, &e, named, fixed);
    let (goal, goal_input, goal_fixed_point) = goal?;
    Some(Mpc {
        horizon: horizon?,
        goal,
        goal_input,
        goal_fixed_point,
        goals: goals?,
        goal_tolerance: goal_tolerance?,
        weights: Weights {
            state: state?,
            input: input?,
            rate: rate?,
            terminal: terminal?,
        },
        modes: modes?,
    })
}

/// The `modes` entry: the modes to build, sorted (both without it).
fn modes(cx: &mut Ctx<'_>, e: &Entries<'_>) -> Option<Vec<Mode>> {
    match e.get("modes") {
        None => Some(vec![Mode::Controller, Mode::Filter]),
        Some(v) => {
            let items: Vec<_> = match &v.value.kind {
                ValueKind::Vector(items) => items.iter().collect(),
                ValueKind::Expr(ex) => vec![ex],
                _ => Vec::new(),
            };
            let mut modes = Vec::new();
            let mut ok = !items.is_empty();
            for it in &items {
                match cx.text(it.span) {
                    "controller" => modes.push(Mode::Controller),
                    "filter" => modes.push(Mode::Filter),
                    other => {
                        cx.error(
                            Diagnostic::new(Code::Modes, format!("unknown mode `{other}`"), it.span, "not a mode")
                                .hint("modes are `controller` (paper eq. 9) and `filter` (eq. 10): `modes = [controller, filter]`"),
                        );
                        ok = false;
                    }
                }
            }
            if items.is_empty() {
                cx.error(
                    Diagnostic::new(
                        Code::Modes,
                        "`modes` must list at least one mode",
                        v.value.span,
                        "empty",
                    )
                    .hint("`modes = [controller, filter]`"),
                );
            }
            modes.sort();
            modes.dedup();
            ok.then_some(modes)
        }
    }
}

pub(crate) fn scenarios(
    cx: &mut Ctx<'_>,
    names: &Names,
    s: &Sections<'_>,
    safe: &[SafeConstraint],
    mpc: &Mpc,
) -> Option<Vec<Scenario>> {
    let modes = &mpc.modes;
    // The goals a scenario may switch between: the spec's, or its one goal.
    let goals: Vec<String> = match (&mpc.goals, &mpc.goal_fixed_point) {
        (g, _) if !g.is_empty() => g.clone(),
        (_, Some(g)) => vec![g.clone()],
        (_, None) => Vec::new(),
    };
    let scope = names.constant_scope();
    let (n, m) = (names.states.len(), names.inputs.len());
    let mut out: Vec<(Scenario, crate::diag::Span)> = Vec::new();
    let mut ok = true;
    for &(name, block) in &s.scenarios {
        if let Some((_, first)) = out.iter().find(|(sc, _)| sc.name == name.name) {
            cx.error(
                Diagnostic::new(
                    Code::DuplicateName,
                    format!("scenario `{}` is defined twice", name.name),
                    name.span,
                    "second definition",
                )
                .label(*first, "first definition"),
            );
            ok = false;
            continue;
        }
        let e = Entries::new(
            cx,
            block,
            "scenario",
            &["x0", "steps", "mode", "u_ref", "goals", "reference"],
        );
        let x0 = e
            .require(cx, "x0", "x0 = [0, 0]")
            .and_then(|v| values::vector(cx, &scope, &v.value, n, "`x0`", &names.states));
        let steps = e.require(cx, "steps", "steps = 300").and_then(|v| {
            let k = values::count(cx, &scope, &v.value, "`steps`")?;
            if k < 1.0 || k > MAX_SCENARIO_STEPS as f64 {
                cx.error(Diagnostic::new(
                    Code::Scenario,
                    format!("{k} steps is out of range"),
                    v.value.span,
                    format!("must be 1 to {MAX_SCENARIO_STEPS}"),
                ));
                return None;
            }
            Some(k as usize)
        });
        let u_ref = match e.get("u_ref") {
            Some(v) => values::vector(cx, &scope, &v.value, m, "`u_ref`", &names.inputs).map(Some),
            None => Some(None),
        };
        let mode = match e.get("mode") {
            Some(v) => match cx.text(v.value.span) {
                "controller" => Some(Mode::Controller),
                "filter" => Some(Mode::Filter),
                other => {
                    cx.error(
                        Diagnostic::new(
                            Code::Modes,
                            format!("unknown mode `{other}`"),
                            v.value.span,
                            "not a mode",
                        )
                        .hint("a scenario runs `mode = controller` or `mode = filter`"),
                    );
                    None
                }
            },
            None => Some(if matches!(u_ref, Some(Some(_))) {
                Mode::Filter
            } else {
                Mode::Controller
            }),
        };
        let steering =
            super::goals::scenario_steering(cx, &scope, &e, name, steps, mode, &goals, n);
        let (Some(x0), Some(steps), Some(u_ref), Some(mode), Some((switches, reference))) =
            (x0, steps, u_ref, mode, steering)
        else {
            ok = false;
            continue;
        };
        let (mx, worst) = margin(safe, &x0);
        if mx < 0.0 {
            let span = e.get("x0").map(|v| v.value.span).unwrap_or(name.span);
            cx.error(
                Diagnostic::new(
                    Code::Scenario,
                    format!("scenario `{}` starts outside the safe set", name.name),
                    span,
                    format!("violates `{}` (g = {mx:.3e})", safe[worst].source),
                )
                .hint("a closed-loop run must start in the safe set"),
            );
            ok = false;
            continue;
        }
        if mode == Mode::Filter && u_ref.is_none() {
            cx.error(
                Diagnostic::new(
                    Code::Scenario,
                    format!("filter scenario `{}` has no reference input", name.name),
                    block.keyword,
                    "mode = filter",
                )
                .hint("a safety filter modifies a reference command: add `u_ref = [...]`"),
            );
            ok = false;
            continue;
        }
        if !modes.contains(&mode) {
            cx.error(
                Diagnostic::new(
                    Code::Scenario,
                    format!(
                        "scenario `{}` runs a mode the spec does not build",
                        name.name
                    ),
                    name.span,
                    "mode not in `mpc.modes`",
                )
                .hint("add the mode to `modes` in the `mpc` section"),
            );
            ok = false;
            continue;
        }
        out.push((
            Scenario {
                name: name.name.clone(),
                x0,
                steps,
                mode,
                reference_input: u_ref,
                goals: switches,
                reference,
            },
            name.span,
        ));
    }
    ok.then(|| out.into_iter().map(|(s, _)| s).collect())
}

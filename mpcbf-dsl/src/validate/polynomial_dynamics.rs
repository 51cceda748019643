//! Polynomial control-affine dynamics: one equation per state, each a
//! polynomial in the states and affine in the inputs, and the explicit
//! Euler map that brings continuous time to discrete time exactly as a
//! polynomial (docs/spec-language.md, "Polynomial dynamics").

use crate::ast::{Derivative, NextMark, TimeKind};
use crate::diag::{Code, Diagnostic, Span};
use crate::poly::{Monomial, Polynomial};
use crate::problem::{ControlAffine, Discretization, Dynamics, Method, PolynomialDynamics, Time};

use super::blocks::Sections;
use super::checked::Checked;
use super::discretization::{self, Kind};
use super::{Ctx, Names};

/// The largest total degree in the states of a polynomial right side.
/// Synthesis squares the closed-loop map in its SOS programs, so degree 3
/// already gives Gram matrices over monomials of degree 3; above it the
/// programs grow faster than build time allows.
pub const MAX_DYNAMICS_DEGREE: u32 = 3;

/// Checks a `dynamics polynomial` block and discretizes it.
pub(crate) fn check(
    cx: &mut Ctx<'_>,
    names: &Names,
    s: &Sections<'_>,
    keyword: Span,
    time: TimeKind,
    equations: &[Derivative],
) -> Option<Checked> {
    let (n, m) = (names.states.len(), names.inputs.len());
    let (time, want) = match time {
        TimeKind::Continuous => (Time::Continuous, NextMark::Prime),
        TimeKind::Discrete => (Time::Discrete, NextMark::Plus),
    };
    // Variables are the states, then the inputs.
    let mut scope = names.state_scope();
    scope.vars.extend(names.inputs.iter().cloned());
    scope.var_kind = "state or input";
    scope.rule = "`dynamics polynomial` must be polynomial in the states and affine in the \
                  inputs; sin, cos, exp and division by a state are not supported yet";
    // Per state: where its equation is, with `f_i` and `g_i`.
    let mut rows: Vec<Option<(Span, Polynomial, Vec<Polynomial>)>> = vec![None; n];
    let mut ok = true;
    for eq in equations {
        let name = &eq.state.name;
        let Some(i) = names.states.iter().position(|s| s == name) else {
            let what = names.kinds.get(name).copied();
            let msg = match what {
                Some(kind) => format!("`{name}` is {kind}, not a state"),
                None => format!("`{name}` is not a state"),
            };
            cx.error(
                Diagnostic::new(Code::StateEquation, msg, eq.state.span, "needs a state").hint(
                    format!("write one equation per state ({})", names.states.join(", ")),
                ),
            );
            ok = false;
            continue;
        };
        if eq.mark != want {
            let (written, needed, kind, meaning) = match want {
                NextMark::Prime => (
                    "+",
                    "'",
                    "continuous",
                    "the next state, for `dynamics polynomial discrete`",
                ),
                NextMark::Plus => (
                    "'",
                    "+",
                    "discrete",
                    "the derivative, for `dynamics polynomial continuous`",
                ),
            };
            cx.error(
                Diagnostic::new(
                    Code::StateEquation,
                    format!("`{name}{written}` in {kind}-time dynamics"),
                    eq.mark_span,
                    format!("`{written}` here"),
                )
                .hint(format!(
                    "{kind}-time dynamics give `{name}{needed} = …`; `{name}{written}` is {meaning}"
                )),
            );
            ok = false;
            continue;
        }
        if let Some((first, _, _)) = &rows[i] {
            cx.error(
                Diagnostic::new(
                    Code::StateEquation,
                    format!("the equation of `{name}` is given twice"),
                    eq.state.span,
                    "again",
                )
                .label(*first, "first here")
                .hint("give one equation per state"),
            );
            ok = false;
            continue;
        }
        let Some(p) = cx.ok(scope.poly(&eq.rhs)) else {
            ok = false;
            continue;
        };
        let Some((f, g)) = split_inputs(cx, names, eq, &p) else {
            ok = false;
            continue;
        };
        rows[i] = Some((eq.state.span, f, g));
    }
    let missing: Vec<&str> = names
        .states
        .iter()
        .zip(&rows)
        .filter(|(_, r)| r.is_none())
        .map(|(s, _)| s.as_str())
        .collect();
    if ok && !missing.is_empty() {
        let mark = match time {
            Time::Continuous => "'",
            Time::Discrete => "+",
        };
        cx.error(
            Diagnostic::new(
                Code::StateEquation,
                format!("no equation for {}", quoted(&missing)),
                keyword,
                "incomplete",
            )
            .hint(format!(
                "every state needs one equation, e.g. `{}{mark} = …`",
                missing[0]
            )),
        );
        return None;
    }
    if !ok {
        return None;
    }
    let (drift, input) = rows.into_iter().flatten().map(|(_, f, g)| (f, g)).unzip();
    let written = ControlAffine { drift, input };
    debug_assert!(written.input.iter().all(|g| g.len() == m));
    let (discretization, discrete) = discretize(cx, names, s, keyword, time, &written)?;
    Some(Checked {
        dynamics: Dynamics {
            time,
            model: written.affine_part(),
        },
        discretization,
        discrete: discrete.affine_part(),
        polynomial: Some(PolynomialDynamics { written, discrete }),
    })
}

fn quoted(names: &[&str]) -> String {
    names
        .iter()
        .map(|s| format!("`{s}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Splits a right side in states and inputs into `f(x)` and `g_j(x)`,
/// reporting an input of degree above 1, a product of inputs, and a degree
/// in the states above [`MAX_DYNAMICS_DEGREE`].
fn split_inputs(
    cx: &mut Ctx<'_>,
    names: &Names,
    eq: &Derivative,
    p: &Polynomial,
) -> Option<(Polynomial, Vec<Polynomial>)> {
    let (n, m) = (names.states.len(), names.inputs.len());
    let span = eq.rhs.span;
    let mut f = Polynomial::zero(n);
    let mut g = vec![Polynomial::zero(n); m];
    for (mono, c) in p.terms() {
        let (xs, us) = mono.0.split_at(n);
        let input_degree: u32 = us.iter().sum();
        if input_degree > 1 {
            let which: Vec<&str> = us
                .iter()
                .zip(&names.inputs)
                .filter(|(e, _)| **e > 0)
                .map(|(_, u)| u.as_str())
                .collect();
            let msg = if which.len() > 1 {
                format!(
                    "the equation of `{}` multiplies inputs {}",
                    eq.state.name,
                    quoted(&which)
                )
            } else {
                format!(
                    "the equation of `{}` has input `{}` to a power above 1",
                    eq.state.name, which[0]
                )
            };
            cx.error(
                Diagnostic::new(Code::InputNotAffine, msg, span, "not affine in the inputs")
                    .hint("dynamics must be control-affine, ẋ = f(x) + g(x)·u: each term holds at most one input, to the first power"),
            );
            return None;
        }
        let state_part = Monomial(xs.to_vec());
        let degree = state_part.degree();
        if degree > MAX_DYNAMICS_DEGREE {
            cx.error(
                Diagnostic::new(
                    Code::Degree,
                    format!(
                        "the equation of `{}` has a term of degree {degree} in the states",
                        eq.state.name
                    ),
                    span,
                    format!("degree {degree}"),
                )
                .hint(format!(
                    "polynomial dynamics may have degree up to {MAX_DYNAMICS_DEGREE} in the states"
                )),
            );
            return None;
        }
        match us.iter().position(|e| *e == 1) {
            None => f.add_term(state_part, c),
            Some(j) => g[j].add_term(state_part, c),
        }
    }
    Some((f, g))
}

/// The discretization of polynomial dynamics: explicit Euler for continuous
/// time (the default, and the only method whose map stays polynomial and
/// control-affine), nothing for discrete time.
fn discretize(
    cx: &mut Ctx<'_>,
    names: &Names,
    s: &Sections<'_>,
    keyword: Span,
    time: Time,
    written: &ControlAffine,
) -> Option<(Discretization, ControlAffine)> {
    let section = match discretization::read(cx, names, s, Kind::Polynomial, time, keyword) {
        Ok(section) => section,
        Err(as_is) => return as_is.map(|d| (d, written.clone())),
    };
    let (method, dt) = (section.method, section.dt);
    let discrete = match (method, dt) {
        (Method::Euler, Some(dt)) => euler(written, dt),
        _ => written.clone(),
    };
    if method == Method::Euler
        && let Some(dt_span) = section.dt_span
        && let Some(i) = (0..written.drift.len()).find(|&i| lost_to_rounding(written, &discrete, i))
    {
        cx.error(
            Diagnostic::new(
                Code::BadTimeStep,
                format!(
                    "dt = {:e} s is so small that the equation of `{}` is lost to rounding",
                    dt.unwrap_or(0.0),
                    names.states[i]
                ),
                dt_span,
                "too small",
            )
            .hint("x + dt·f(x) rounds back to x; dt is the control period in seconds, e.g. `dt = 0.01`"),
        );
        return None;
    }
    let plant = section.plant(cx, time)?;
    Some((Discretization { method, dt, plant }, discrete))
}

/// `x⁺ = x + dt·(f(x) + g(x) u)`.
pub(crate) fn euler(c: &ControlAffine, dt: f64) -> ControlAffine {
    let n = c.drift.len();
    ControlAffine {
        drift: c
            .drift
            .iter()
            .enumerate()
            .map(|(i, f)| Polynomial::var(n, i).add(&f.scale(dt)))
            .collect(),
        input: c
            .input
            .iter()
            .map(|g| g.iter().map(|g| g.scale(dt)).collect())
            .collect(),
    }
}

/// Whether Euler lost state `i`'s own linear rate to rounding: `1 + dt·a`
/// rounded back to exactly 1 although `a ≠ 0`.
fn lost_to_rounding(written: &ControlAffine, discrete: &ControlAffine, i: usize) -> bool {
    let n = written.drift.len();
    let own = Monomial::var(n, i);
    written.drift[i].coeff(&own) != 0.0 && discrete.drift[i].coeff(&own) == 1.0
}

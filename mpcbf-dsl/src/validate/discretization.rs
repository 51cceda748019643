//! The `discretization` section, read once for both kinds of dynamics: its
//! entries (`method`, `dt`, `plant`), the sample time and the plant. Each
//! kind then computes its own discrete model from what this returns
//! (`dynamics`: ZOH or Euler of the matrices; `polynomial`: the Euler map).
//!
//! Assumes: the dynamics' kind and time are known. Guarantees: a method the
//! kind supports, a positive `dt` for continuous time, and a plant that
//! applies to the dynamics' time, or located errors.

use crate::diag::{Code, Diagnostic, Span};
use crate::problem::{Discretization, Method, Plant, Time};

use super::blocks::{Entries, Sections};
use super::values;
use super::{Ctx, Names};

/// Which dynamics the section discretizes: the methods and the hints
/// differ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Kind {
    /// `dynamics continuous|discrete { A, B, c }`: `zoh` or `euler`, which
    /// continuous time must name.
    Matrix,
    /// `dynamics polynomial …`: only `euler`, the default.
    Polynomial,
}

/// A read section: the method and `dt`, with the entries kept for the
/// plant, which is read after the discrete model is checked.
pub(crate) struct Section<'s> {
    pub method: Method,
    pub dt: Option<f64>,
    /// Where `dt` is written, for the errors the discrete model's checks
    /// report on it.
    pub dt_span: Option<Span>,
    /// The section's keyword.
    pub keyword: Span,
    entries: Entries<'s>,
}

impl Section<'_> {
    /// The `plant` entry: `model` (the default) or `continuous`, which only
    /// continuous-time dynamics have. `None` after reporting.
    pub fn plant(&self, cx: &mut Ctx<'_>, time: Time) -> Option<Plant> {
        plant(cx, &self.entries, time)
    }
}

/// The section of `s`, or `Err(Some(d))` for a discrete-time spec without
/// one (the model is used as it is, as `d`'s `Discretization` says), or
/// `Err(None)` after reporting. `dynamics` is the dynamics' keyword, where a
/// missing section of continuous-time dynamics is reported.
pub(crate) fn read<'s>(
    cx: &mut Ctx<'_>,
    names: &Names,
    s: &Sections<'s>,
    kind: Kind,
    time: Time,
    dynamics: Span,
) -> Result<Section<'s>, Option<Discretization>> {
    let Some(block) = s.discretization else {
        if time == Time::Continuous {
            let hint = match kind {
                Kind::Matrix => {
                    "add `discretization { method = zoh, dt = 0.01 }` (or `method = euler`)"
                }
                Kind::Polynomial => "add `discretization { method = euler, dt = 0.01 }`",
            };
            cx.error(
                Diagnostic::new(
                    Code::Discretization,
                    "continuous-time dynamics need a `discretization` section",
                    dynamics,
                    "continuous time",
                )
                .hint(hint),
            );
            return Err(None);
        }
        return Err(Some(Discretization {
            method: Method::None,
            dt: None,
            plant: Plant::Model,
        }));
    };
    let e = Entries::new(cx, block, "discretization", &["method", "dt", "plant"]);
    let dt_span = e.get("dt").map(|v| v.value.span);
    let dt = sample_time(cx, names, &e, time).ok_or(None)?;
    let method = method(cx, &e, kind, time).ok_or(None)?;
    Ok(Section {
        method,
        dt,
        dt_span,
        keyword: block.keyword,
        entries: e,
    })
}

/// The `method` entry for `kind` at `time`; `None` after reporting.
fn method(cx: &mut Ctx<'_>, e: &Entries<'_>, kind: Kind, time: Time) -> Option<Method> {
    match (time, e.get("method")) {
        (Time::Discrete, Some(v)) => {
            let hint = match kind {
                Kind::Matrix => {
                    "for `dynamics discrete`, `discretization` only gives `dt`, which labels time axes"
                }
                Kind::Polynomial => {
                    "for `dynamics polynomial discrete`, `discretization` only gives `dt`, which labels time axes"
                }
            };
            cx.error(
                Diagnostic::new(
                    Code::Discretization,
                    "discrete-time dynamics are not discretized again",
                    v.key.span,
                    "remove this",
                )
                .hint(hint),
            );
            None
        }
        (Time::Discrete, None) => Some(Method::None),
        (Time::Continuous, None) => match kind {
            Kind::Matrix => {
                e.require(cx, "method", "method = zoh");
                None
            }
            Kind::Polynomial => Some(Method::Euler),
        },
        (Time::Continuous, Some(v)) => match (kind, cx.text(v.value.span)) {
            (Kind::Matrix, "zoh") => Some(Method::Zoh),
            (_, "euler") => Some(Method::Euler),
            (Kind::Matrix, other) => {
                cx.error(
                    Diagnostic::new(
                        Code::Discretization,
                        format!("unknown discretization method `{other}`"),
                        v.value.span,
                        "unknown method",
                    )
                    .hint("use `zoh` (exact zero-order hold) or `euler` (forward Euler)"),
                );
                None
            }
            (Kind::Polynomial, other) => {
                let hint = if other == "zoh" {
                    "the zero-order hold of a nonlinear field has no closed form, and a certificate must cover \
                     the map exactly; use `method = euler`, x⁺ = x + dt·(f(x) + g(x)u), which stays polynomial"
                } else {
                    "polynomial dynamics are discretized by `euler`, x⁺ = x + dt·(f(x) + g(x)u)"
                };
                cx.error(
                    Diagnostic::new(
                        Code::Discretization,
                        format!("`{other}` does not apply to polynomial dynamics"),
                        v.value.span,
                        "not for polynomial dynamics",
                    )
                    .hint(hint),
                );
                None
            }
        },
    }
}

/// The `dt` entry of a `discretization` block: `Some(None)` when it may be
/// omitted (discrete time), `None` after reporting a missing or
/// non-positive one.
fn sample_time(
    cx: &mut Ctx<'_>,
    names: &Names,
    e: &Entries<'_>,
    time: Time,
) -> Option<Option<f64>> {
    match e.get("dt") {
        Some(v) => {
            let dt = values::number(cx, &names.constant_scope(), &v.value, "dt")?;
            if dt <= 0.0 {
                cx.error(
                    Diagnostic::new(
                        Code::BadTimeStep,
                        format!("the sample time must be positive, got {dt}"),
                        v.value.span,
                        "dt ≤ 0",
                    )
                    .hint("dt is the control period in seconds, e.g. `dt = 0.01`"),
                );
                return None;
            }
            Some(Some(dt))
        }
        None if time == Time::Continuous => {
            e.require(cx, "dt", "dt = 0.01");
            None
        }
        None => Some(None),
    }
}

/// The `plant` entry of a `discretization` block: `model` (the default)
/// or `continuous`, which only continuous-time dynamics have. `None` after
/// reporting.
fn plant(cx: &mut Ctx<'_>, e: &Entries<'_>, time: Time) -> Option<Plant> {
    let Some(v) = e.get("plant") else {
        return Some(Plant::Model);
    };
    let plant = match cx.text(v.value.span) {
        "model" => Plant::Model,
        "continuous" => Plant::Continuous,
        other => {
            cx.error(
                Diagnostic::new(
                    Code::Discretization,
                    format!("unknown plant `{other}`"),
                    v.value.span,
                    "unknown plant",
                )
                .hint("use `plant = continuous` (certify the sampled continuous-time field) or `plant = model` (the discrete-time model, the default)"),
            );
            return None;
        }
    };
    if plant == Plant::Continuous && time == Time::Discrete {
        cx.error(
            Diagnostic::new(
                Code::Discretization,
                "discrete-time dynamics have no continuous plant",
                v.value.span,
                "with discrete-time dynamics",
            )
            .hint("`plant = continuous` certifies a continuous-time field sampled every dt; write the dynamics as `dynamics continuous` (or `dynamics polynomial continuous`), or remove the entry"),
        );
        return None;
    }
    Some(plant)
}

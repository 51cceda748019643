//! The optional `disturbance` section: a box bound on the additive
//! disturbance `w` of the discrete-time model, `x⁺ = f_d(x, u) + w`.
//!
//! Each line bounds one state, as input bounds do: `-0.001 <= x <= 0.001`,
//! or one side per line. A state the section does not name has no
//! disturbance. Robust sets and the tube tightening (mpcbf-codegen's
//! `tube`) are exact for safe-set polynomials of degree at most 2, so a
//! higher degree is refused here rather than certified loosely.

use crate::diag::{Code, Diagnostic, Span};
use crate::poly::Polynomial;
use crate::problem::{Disturbance, SafeConstraint};

use super::blocks::Sections;
use super::sets::{Inequality, inequalities};
use super::{Ctx, Names};

/// The largest safe-set degree the tightening covers.
pub const MAX_ROBUST_SAFE_SET_DEGREE: u32 = 2;

/// `Some(None)` without the section, `Some(Some(W))` with a valid one, and
/// `None` (errors reported) otherwise.
pub(crate) fn disturbance(
    cx: &mut Ctx<'_>,
    names: &Names,
    s: &Sections<'_>,
    safe_set: Option<&[SafeConstraint]>,
) -> Option<Option<Disturbance>> {
    let Some(block) = s.disturbance else {
        return Some(None);
    };
    let n = names.states.len();
    let mut scope = names.state_scope();
    scope.rule = "a disturbance bound must be a constant";
    let mut lower: Vec<Option<(f64, Span)>> = vec![None; n];
    let mut upper: Vec<Option<(f64, Span)>> = vec![None; n];
    let (found, mut ok) = inequalities(cx, &block.constraints, &scope);
    for Inequality {
        lo: pl,
        hi: ph,
        span,
        ..
    } in found
    {
        // `a ≤ x_i` bounds x_i from below, `x_i ≤ b` from above.
        let bound = match (bare_state(&pl, n), bare_state(&ph, n)) {
            (None, Some(i)) => pl.as_constant().map(|v| (i, v, false)),
            (Some(i), None) => ph.as_constant().map(|v| (i, v, true)),
            _ => None,
        };
        let Some((i, value, is_upper)) = bound else {
            cx.error(
                Diagnostic::new(
                    Code::DisturbanceBound,
                    "a disturbance entry bounds one state by constants",
                    span,
                    "not a bound on one state",
                )
                .hint(
                    "write one line per state the disturbance enters, e.g. `-0.001 <= x <= 0.001`",
                ),
            );
            ok = false;
            continue;
        };
        let slot = if is_upper {
            &mut upper[i]
        } else {
            &mut lower[i]
        };
        if let Some((_, first)) = slot {
            cx.error(
                Diagnostic::new(
                    Code::DuplicateSection,
                    format!(
                        "the disturbance on `{}` is bounded twice on the same side",
                        names.states[i]
                    ),
                    span,
                    "second bound",
                )
                .label(*first, "first bound"),
            );
            ok = false;
        } else {
            *slot = Some((value, span));
        }
    }
    let mut w = Disturbance {
        lower: vec![0.0; n],
        upper: vec![0.0; n],
    };
    for i in 0..n {
        match (lower[i], upper[i]) {
            (None, None) => {}
            (Some((l, ls)), Some((u, us))) => {
                if l > u {
                    cx.error(
                        Diagnostic::new(
                            Code::BoundOrder,
                            format!(
                                "the disturbance bounds of `{}` are reversed: lower {l} is above upper {u}",
                                names.states[i]
                            ),
                            ls,
                            format!("lower bound {l}"),
                        )
                        .label(us, format!("upper bound {u}"))
                        .hint("swap them: `lo <= state <= hi`"),
                    );
                    ok = false;
                }
                w.lower[i] = l;
                w.upper[i] = u;
            }
            (Some((_, span)), None) | (None, Some((_, span))) => {
                cx.error(
                    Diagnostic::new(
                        Code::DisturbanceBound,
                        format!(
                            "the disturbance on `{}` is bounded on one side only",
                            names.states[i]
                        ),
                        span,
                        "one side",
                    )
                    .hint(format!(
                        "a disturbance must be bounded on both sides: `lo <= {} <= hi`",
                        names.states[i]
                    )),
                );
                ok = false;
            }
        }
    }
    // Only degree ≤ 2 safe sets have an exact tightening.
    for c in safe_set.unwrap_or(&[]) {
        if c.degree > MAX_ROBUST_SAFE_SET_DEGREE {
            let at = crate::diag::line_span(cx.source, c.line);
            cx.error(
                Diagnostic::new(
                    Code::Unsupported,
                    format!(
                        "a disturbance needs safe-set polynomials of degree at most {MAX_ROBUST_SAFE_SET_DEGREE}, but `{}` has degree {}",
                        c.source, c.degree
                    ),
                    block.keyword,
                    "this section",
                )
                .label(at, format!("degree {}", c.degree))
                .hint("the tube tightening is exact for halfspaces and quadratics (boxes, balls, ellipsoids, round obstacles); describe the safe set with those, or drop the disturbance section"),
            );
            ok = false;
        }
    }
    ok.then_some(Some(w))
}

/// The state `p` is, if it is exactly one bare state.
fn bare_state(p: &Polynomial, n: usize) -> Option<usize> {
    (0..n).find(|&i| p == &Polynomial::var(n, i))
}

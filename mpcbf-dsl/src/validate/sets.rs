//! The safe set (polynomial inequalities in the states) and the input
//! constraints (bounds and polytopic rows).

use crate::ast::{Cmp, Constraint};
use crate::diag::{Code, Diagnostic, Span, line_col};
use crate::expr::Scope;
use crate::poly::{Monomial, Polynomial};
use crate::problem::{ConstraintKind, InputBound, InputRow, SafeConstraint};

use super::blocks::Sections;
use super::{Ctx, Names};

/// The highest degree a safe-set polynomial may have. Synthesis certifies
/// containment with SOS multipliers whose size grows quickly with the
/// degree; 4 covers boxes, balls, ellipsoids and superellipses.
pub const MAX_SAFE_SET_DEGREE: u32 = 4;

/// The inequalities of a constraint, one `lhs ≤ rhs` pair at a time, or an
/// error if a chain mixes directions.
pub(crate) fn pairs<'c>(
    cx: &mut Ctx<'_>,
    c: &'c Constraint,
) -> Option<Vec<(&'c crate::ast::Expr, &'c crate::ast::Expr)>> {
    if c.cmps.len() == 2 && c.cmps[0] != c.cmps[1] {
        cx.error(
            Diagnostic::new(
                Code::Syntax,
                "a chained comparison must go one way",
                c.span,
                "mixes `<=` and `>=`",
            )
            .hint("write `lo <= expr <= hi`, or split it into two constraints"),
        );
        return None;
    }
    Some(
        c.cmps
            .iter()
            .enumerate()
            .map(|(k, cmp)| match cmp {
                Cmp::Le => (&c.operands[k], &c.operands[k + 1]),
                Cmp::Ge => (&c.operands[k + 1], &c.operands[k]),
            })
            .collect(),
    )
}

/// One inequality `lo ≤ hi` of a constraint block, both sides as
/// polynomials.
pub(crate) struct Inequality<'c> {
    /// The constraint it comes from (a chain gives two).
    pub constraint: &'c Constraint,
    /// The smaller side.
    pub lo: Polynomial,
    /// The larger side.
    pub hi: Polynomial,
    /// From `lo` to `hi` in the source.
    pub span: Span,
}

/// Every inequality of `constraints` in `scope`, chains split in pairs. The
/// errors are reported; the flag says whether every one was converted.
pub(crate) fn inequalities<'c>(
    cx: &mut Ctx<'_>,
    constraints: &'c [Constraint],
    scope: &Scope,
) -> (Vec<Inequality<'c>>, bool) {
    let mut out = Vec::new();
    let mut ok = true;
    for c in constraints {
        let Some(pairs) = pairs(cx, c) else {
            ok = false;
            continue;
        };
        for (lo, hi) in pairs {
            let (Some(pl), Some(ph)) = (cx.ok(scope.poly(lo)), cx.ok(scope.poly(hi))) else {
                ok = false;
                continue;
            };
            out.push(Inequality {
                constraint: c,
                lo: pl,
                hi: ph,
                span: lo.span.join(hi.span),
            });
        }
    }
    (out, ok)
}

pub(crate) fn safe_set(
    cx: &mut Ctx<'_>,
    names: &Names,
    s: &Sections<'_>,
) -> Option<Vec<SafeConstraint>> {
    let block = s.safe_set?;
    let scope = names.state_scope();
    let mut out = Vec::new();
    if block.constraints.is_empty() {
        cx.error(
            Diagnostic::new(Code::MissingSection, "the safe set has no constraints", block.keyword, "empty")
                .hint("give at least one bound on the states, e.g. `x^2 + y^2 <= 1`; invariant sets must be bounded"),
        );
        return None;
    }
    let (found, mut ok) = inequalities(cx, &block.constraints, &scope);
    for Inequality {
        constraint: c,
        lo: pl,
        hi: ph,
        span,
    } in found
    {
        // Safe means g = hi − lo ≥ 0.
        let g = ph.sub(&pl);
        let degree = g.degree();
        if degree == 0 {
            cx.error(
                Diagnostic::new(
                    Code::Degree,
                    "this constraint does not depend on any state",
                    span,
                    "constant",
                )
                .hint(format!(
                    "a safe-set constraint is a polynomial in the states ({})",
                    names.states.join(", ")
                )),
            );
            ok = false;
            continue;
        }
        if degree > MAX_SAFE_SET_DEGREE {
            cx.error(
                Diagnostic::new(
                    Code::Degree,
                    format!("this constraint has degree {degree}"),
                    span,
                    format!("degree {degree}"),
                )
                .hint(format!(
                    "safe-set polynomials may have degree up to {MAX_SAFE_SET_DEGREE}"
                )),
            );
            ok = false;
            continue;
        }
        let kind = match degree {
            1 => ConstraintKind::Halfspace,
            2 => ConstraintKind::Quadratic,
            _ => ConstraintKind::Polynomial,
        };
        out.push(SafeConstraint {
            source: collapse_ws(cx.text(c.span)),
            line: line_col(cx.source, c.span.start).0,
            g,
            degree,
            kind,
        });
    }
    ok.then_some(out)
}

fn collapse_ws(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

pub(crate) struct Bounds {
    pub bounds: Vec<InputBound>,
    pub rows: Vec<InputRow>,
}

pub(crate) fn input_constraints(
    cx: &mut Ctx<'_>,
    names: &Names,
    s: &Sections<'_>,
) -> Option<Bounds> {
    let block = s.input_constraints?;
    let m = names.inputs.len();
    let scope = names.input_scope();
    let mut lower: Vec<Option<(f64, Span)>> = vec![None; m];
    let mut upper: Vec<Option<(f64, Span)>> = vec![None; m];
    let mut rows = Vec::new();
    let (found, mut ok) = inequalities(cx, &block.constraints, &scope);
    for Inequality {
        lo: pl,
        hi: ph,
        span,
        ..
    } in found
    {
        // p = lo − hi ≤ 0 must be affine in the inputs.
        let p = pl.sub(&ph);
        if p.degree() > 1 {
            cx.error(
                Diagnostic::new(
                    Code::NonLinearInputConstraint,
                    "input constraints must be linear in the inputs",
                    span,
                    format!("degree {}", p.degree()),
                )
                .hint("write bounds `lo <= u <= hi` or linear rows such as `u1 + u2 <= 1`"),
            );
            ok = false;
            continue;
        }
        let coeffs: Vec<f64> = (0..m).map(|i| p.coeff(&Monomial::var(m, i))).collect();
        let k = p.coeff(&Monomial::one(m));
        let nonzero: Vec<usize> = (0..m).filter(|&i| coeffs[i] != 0.0).collect();
        match nonzero.as_slice() {
            [] => {
                cx.error(
                    Diagnostic::new(
                        Code::NonLinearInputConstraint,
                        "this constraint does not depend on any input",
                        span,
                        "constant",
                    )
                    .hint(format!(
                        "input constraints bound the inputs ({})",
                        names.inputs.join(", ")
                    )),
                );
                ok = false;
            }
            // A single input with a unit coefficient is a bound.
            [i] if is_bare_input(&pl, &ph, *i, m) => {
                let (slot, value) = if coeffs[*i] > 0.0 {
                    (&mut upper[*i], -k)
                } else {
                    (&mut lower[*i], k)
                };
                if let Some((_, first)) = slot {
                    cx.error(
                        Diagnostic::new(
                            Code::DuplicateSection,
                            format!(
                                "input `{}` is bounded twice on the same side",
                                names.inputs[*i]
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
            _ => rows.push(InputRow {
                source: collapse_ws(cx.text(span)),
                coeffs,
                upper: -k,
            }),
        }
    }
    let mut bounds = Vec::new();
    for i in 0..m {
        match (lower[i], upper[i]) {
            (Some((l, ls)), Some((u, us))) => {
                if l >= u {
                    cx.error(
                        Diagnostic::new(
                            Code::BoundOrder,
                            format!("the bounds of `{}` leave no room: lower {l} is not below upper {u}", names.inputs[i]),
                            ls,
                            format!("lower bound {l}"),
                        )
                        .label(us, format!("upper bound {u}"))
                        .hint("the lower bound must be strictly below the upper bound; swap them if they are reversed"),
                    );
                    ok = false;
                }
                bounds.push(InputBound {
                    input: names.inputs[i].clone(),
                    lower: l,
                    upper: u,
                });
            }
            (lo, hi) => {
                let side = match (lo, hi) {
                    (None, None) => "no bounds",
                    (None, _) => "no lower bound",
                    _ => "no upper bound",
                };
                cx.error(
                    Diagnostic::new(
                        Code::UnboundedInput,
                        format!("input `{}` has {side}", names.inputs[i]),
                        block.keyword,
                        "in this section",
                    )
                    .hint(format!(
                        "every actuator saturates somewhere: add `lo <= {} <= hi`",
                        names.inputs[i]
                    )),
                );
                ok = false;
            }
        }
    }
    ok.then_some(Bounds { bounds, rows })
}

/// Whether `lo ≤ hi` has the bare input `u_i` alone on one side and a
/// constant on the other, which makes it a bound rather than a row.
fn is_bare_input(lo: &Polynomial, hi: &Polynomial, i: usize, m: usize) -> bool {
    let bare = Polynomial::var(m, i);
    (lo == &bare && hi.as_constant().is_some()) || (hi == &bare && lo.as_constant().is_some())
}

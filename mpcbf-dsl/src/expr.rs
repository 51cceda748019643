//! Evaluation of expressions: to numbers where a number is expected, and to
//! polynomials in the states (or inputs) where a polynomial is expected.

use std::collections::BTreeMap;

use crate::ast::{BinOp, Expr, ExprKind};
use crate::diag::{Code, Diagnostic, Span};
use crate::poly::Polynomial;

/// The largest total degree an expression may reach while being expanded.
/// It bounds the work of expansion; the validator applies the (lower)
/// degree limits of each context afterwards.
pub const MAX_EXPANSION_DEGREE: u32 = 8;

/// Built-in functions, usable on constant arguments.
pub const FUNCTIONS: &[&str] = &["sqrt", "exp", "ln", "sin", "cos", "tan", "abs"];

/// Built-in constants.
pub const BUILTIN_CONSTANTS: &[(&str, f64)] = &[("pi", std::f64::consts::PI)];

/// What names mean while evaluating one expression.
#[derive(Debug, Clone, Default)]
pub struct Scope {
    /// Variables of the polynomial, in order.
    pub vars: Vec<String>,
    /// User constants defined so far.
    pub consts: BTreeMap<String, f64>,
    /// Other known names that are not allowed here, with what they are, so
    /// the error can say "`u` is an input" rather than "unknown name".
    pub others: BTreeMap<String, &'static str>,
    /// What the variables are called in messages ("state", "input").
    pub var_kind: &'static str,
    /// The rule of the section the expression is in, for hints that speak
    /// of that section ("the safe set must be polynomial in the states").
    pub rule: &'static str,
}

impl Scope {
    /// A scope where only constants are allowed.
    pub fn constants(
        consts: &BTreeMap<String, f64>,
        others: &BTreeMap<String, &'static str>,
    ) -> Self {
        Scope {
            vars: Vec::new(),
            consts: consts.clone(),
            others: others.clone(),
            var_kind: "variable",
            rule: "this value must be a constant",
        }
    }

    /// Evaluates `e` to a number, or explains why it is not one.
    pub fn number(&self, e: &Expr) -> Result<f64, Diagnostic> {
        let p = self.poly(e)?;
        p.as_constant().ok_or_else(|| {
            Diagnostic::new(
                Code::WrongShape,
                "expected a number",
                e.span,
                "this depends on a variable",
            )
        })
    }

    /// Evaluates `e` to a polynomial in `self.vars`.
    pub fn poly(&self, e: &Expr) -> Result<Polynomial, Diagnostic> {
        let n = self.vars.len();
        let p = match &e.kind {
            ExprKind::Number(text) => {
                let v: f64 = text.parse().map_err(|_| {
                    Diagnostic::new(
                        Code::Syntax,
                        format!("`{text}` is not a number"),
                        e.span,
                        "here",
                    )
                })?;
                Polynomial::constant(n, v)
            }
            ExprKind::Name(name) => self.name(name, e)?,
            ExprKind::Neg(inner) => self.poly(inner)?.scale(-1.0),
            ExprKind::Chain(first, rest) => {
                // Left to right, as the left-nested tree `((a op b) op c) …`
                // would be evaluated: each partial result is checked, and
                // reported, over the span it covers.
                let mut acc = self.poly(first)?;
                for (op, b) in rest {
                    let span = first.span.join(b.span);
                    acc = self.binary(*op, acc, b, span)?;
                }
                acc
            }
            ExprKind::Pow(base, exp) => {
                let pb = self.poly(base)?;
                let pe = self.poly(exp)?;
                let Some(ev) = pe.as_constant() else {
                    return Err(Diagnostic::new(
                        Code::NotPolynomial,
                        "an exponent that depends on a variable",
                        exp.span,
                        "this exponent is not a constant",
                    ));
                };
                match pb.as_constant() {
                    Some(bv) => Polynomial::constant(n, libm::pow(bv, ev)),
                    None => {
                        if ev < 0.0 || ev.fract() != 0.0 {
                            return Err(Diagnostic::new(
                                Code::NotPolynomial,
                                format!("a variable raised to the power {ev}"),
                                exp.span,
                                "polynomials need a whole, non-negative exponent",
                            ));
                        }
                        if pb.degree() as f64 * ev > MAX_EXPANSION_DEGREE as f64 {
                            return Err(too_high(e.span));
                        }
                        pb.pow(ev as u32)
                    }
                }
            }
            ExprKind::Call(f, args) => {
                if !FUNCTIONS.contains(&f.name.as_str()) {
                    return Err(Diagnostic::new(
                        Code::UnknownName,
                        format!("unknown function `{}`", f.name),
                        f.span,
                        "not a built-in function",
                    )
                    .hint(format!(
                        "the built-in functions are: {}",
                        FUNCTIONS.join(", ")
                    )));
                }
                if args.len() != 1 {
                    return Err(Diagnostic::new(
                        Code::BadArithmetic,
                        format!("`{}` takes one argument, got {}", f.name, args.len()),
                        e.span,
                        "here",
                    ));
                }
                let a = self.poly(&args[0])?;
                let Some(x) = a.as_constant() else {
                    return Err(Diagnostic::new(
                        Code::NotPolynomial,
                        format!("`{}` of an expression that depends on a variable", f.name),
                        args[0].span,
                        "not a constant",
                    )
                    .hint(format!(
                        "built-in functions apply to constants only; {}",
                        self.rule
                    )));
                };
                let v = match f.name.as_str() {
                    "sqrt" if x < 0.0 => {
                        return Err(Diagnostic::new(
                            Code::BadArithmetic,
                            format!("square root of the negative number {x}"),
                            args[0].span,
                            "negative",
                        ));
                    }
                    "ln" if x <= 0.0 => {
                        return Err(Diagnostic::new(
                            Code::BadArithmetic,
                            format!("logarithm of the non-positive number {x}"),
                            args[0].span,
                            "not positive",
                        ));
                    }
                    "sqrt" => x.sqrt(),
                    "exp" => libm::exp(x),
                    "ln" => libm::log(x),
                    "sin" => libm::sin(x),
                    "cos" => libm::cos(x),
                    "tan" => libm::tan(x),
                    _ => x.abs(),
                };
                Polynomial::constant(n, v)
            }
        };
        if !p.is_finite() {
            return Err(non_finite(e.span));
        }
        Ok(p)
    }

    /// `acc op b`, where `acc` is the chain evaluated up to `b` and `span`
    /// covers the chain up to and including `b`.
    fn binary(
        &self,
        op: BinOp,
        pa: Polynomial,
        b: &Expr,
        span: Span,
    ) -> Result<Polynomial, Diagnostic> {
        let pb = self.poly(b)?;
        let p = match op {
            BinOp::Add => pa.add(&pb),
            BinOp::Sub => pa.sub(&pb),
            BinOp::Mul => {
                if pa.degree() + pb.degree() > MAX_EXPANSION_DEGREE {
                    return Err(too_high(span));
                }
                pa.mul(&pb)
            }
            BinOp::Div => {
                let d = pb.as_constant().ok_or_else(|| {
                    Diagnostic::new(
                        Code::NotPolynomial,
                        "division by an expression that depends on a variable",
                        b.span,
                        "this divisor is not a constant",
                    )
                    .hint("a polynomial can only be divided by a constant; multiply the inequality through instead")
                })?;
                if d == 0.0 {
                    return Err(Diagnostic::new(
                        Code::BadArithmetic,
                        "division by zero",
                        b.span,
                        "this is zero",
                    ));
                }
                pa.scale(1.0 / d)
            }
        };
        if !p.is_finite() {
            return Err(non_finite(span));
        }
        Ok(p)
    }

    fn name(&self, name: &str, e: &Expr) -> Result<Polynomial, Diagnostic> {
        let n = self.vars.len();
        if let Some(i) = self.vars.iter().position(|v| v == name) {
            return Ok(Polynomial::var(n, i));
        }
        if let Some(&v) = self.consts.get(name) {
            return Ok(Polynomial::constant(n, v));
        }
        if let Some((_, v)) = BUILTIN_CONSTANTS.iter().find(|(k, _)| *k == name) {
            return Ok(Polynomial::constant(n, *v));
        }
        if let Some(what) = self.others.get(name) {
            let allowed = if self.vars.is_empty() {
                "only constants are allowed here".to_string()
            } else {
                format!("only {}s and constants are allowed here", self.var_kind)
            };
            let code = if self.var_kind == "state" {
                Code::NotAState
            } else {
                Code::UnknownName
            };
            return Err(Diagnostic::new(
                code,
                format!(
                    "`{name}` is {what}, not a {}",
                    if self.vars.is_empty() {
                        "constant"
                    } else {
                        self.var_kind
                    }
                ),
                e.span,
                allowed,
            ));
        }
        let mut known: Vec<&str> = self.vars.iter().map(String::as_str).collect();
        known.extend(self.consts.keys().map(String::as_str));
        let mut d = Diagnostic::new(
            Code::UnknownName,
            format!("unknown name `{name}`"),
            e.span,
            "not defined",
        );
        if let Some(s) = closest(name, &known) {
            d = d.hint(format!("did you mean `{s}`?"));
        } else if !known.is_empty() {
            d = d.hint(format!("names known here: {}", known.join(", ")));
        } else {
            d = d.hint("define it first with `const NAME = value`");
        }
        Err(d)
    }
}

fn too_high(span: Span) -> Diagnostic {
    Diagnostic::new(
        Code::Degree,
        format!("this expands to a polynomial of degree above {MAX_EXPANSION_DEGREE}"),
        span,
        "degree too high",
    )
}

fn non_finite(span: Span) -> Diagnostic {
    Diagnostic::new(
        Code::NonFinite,
        "this evaluates to a number that is not finite",
        span,
        "overflows or is undefined",
    )
    .hint("every number in a spec must be finite")
}

/// The known name closest to `name` by edit distance, if any is close.
pub fn closest<'a>(name: &str, known: &[&'a str]) -> Option<&'a str> {
    known
        .iter()
        .map(|k| (edit_distance(name, k), *k))
        .filter(|(d, k)| *d <= 2.max(k.len() / 3) && *d < k.len().max(name.len()))
        .min()
        .map(|(_, k)| k)
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur.push(sub.min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}

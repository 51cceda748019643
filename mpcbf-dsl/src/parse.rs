//! Pass 1, `parse`: source text to the syntax tree. Syntax errors become
//! diagnostics with a human description of what was expected.

use pest::Parser;
use pest::iterators::Pair;

use crate::ast::*;
use crate::diag::{Code, Diagnostic, Span};

/// The generated parser lives in its own module: pest derives a public
/// `Rule` enum that is an implementation detail of this pass.
mod generated {
    #![allow(missing_docs)]
    #[derive(pest_derive::Parser)]
    #[grammar = "grammar.pest"]
    pub struct SpecParser;
}
use generated::{Rule, SpecParser};

/// Parses a spec into its syntax tree.
pub fn parse(source: &str) -> Result<Spec, Diagnostic> {
    let mut pairs = SpecParser::parse(Rule::spec, source)
        .map_err(|e| unbalanced_bracket(source).unwrap_or_else(|| syntax_error(source, e)))?;
    let spec = pairs
        .next()
        .expect("the spec rule always produces one pair");
    let mut items = Vec::new();
    for pair in spec.into_inner() {
        if pair.as_rule() == Rule::EOI {
            continue;
        }
        items.push(item(pair));
    }
    Ok(Spec { items })
}

fn span(p: &Pair<'_, Rule>) -> Span {
    p.as_span().into()
}

fn ident(p: Pair<'_, Rule>) -> Ident {
    Ident {
        name: p.as_str().to_string(),
        span: span(&p),
    }
}

fn item(p: Pair<'_, Rule>) -> Item {
    let whole = span(&p);
    let rule = p.as_rule();
    let mut inner = p.into_inner();
    let keyword = inner.next().expect("every item starts with a keyword");
    let kw = span(&keyword);
    match rule {
        Rule::system_decl => Item::System {
            keyword: kw,
            name: ident(inner.next().expect("grammar")),
        },
        Rule::states_decl => Item::States {
            keyword: kw,
            names: ident_list(inner.next().expect("grammar")),
        },
        Rule::inputs_decl => Item::Inputs {
            keyword: kw,
            names: ident_list(inner.next().expect("grammar")),
        },
        Rule::const_decl => {
            // For `const`, the first pair is the keyword and the name follows.
            let name = ident(inner.next().expect("grammar"));
            Item::Const {
                name,
                value: expr(inner.next().expect("grammar")),
            }
        }
        Rule::dynamics_block => {
            let time = match inner.next().expect("grammar").as_str() {
                "continuous" => TimeKind::Continuous,
                _ => TimeKind::Discrete,
            };
            Item::Dynamics {
                time,
                block: assign_block(kw, whole, inner),
            }
        }
        Rule::poly_dynamics_block => {
            let mut time = TimeKind::Discrete;
            let mut derivatives = Vec::new();
            for p in inner {
                match p.as_rule() {
                    Rule::time_kind if p.as_str() == "continuous" => time = TimeKind::Continuous,
                    Rule::derivative => {
                        let mut i = p.into_inner();
                        let state = ident(i.next().expect("grammar"));
                        let mark = i.next().expect("grammar");
                        derivatives.push(Derivative {
                            state,
                            mark: if mark.as_str() == "'" {
                                NextMark::Prime
                            } else {
                                NextMark::Plus
                            },
                            mark_span: mark.as_span().into(),
                            rhs: expr(i.next().expect("grammar")),
                        });
                    }
                    _ => {}
                }
            }
            Item::PolyDynamics {
                keyword: kw,
                time,
                derivatives,
                span: whole,
            }
        }
        Rule::discretization_block => Item::Discretization(assign_block(kw, whole, inner)),
        Rule::mpc_block => Item::Mpc(assign_block(kw, whole, inner)),
        Rule::fixed_points_block => Item::FixedPoints(assign_block(kw, whole, inner)),
        Rule::scenario_block => {
            let name = ident(inner.next().expect("grammar"));
            Item::Scenario {
                name,
                block: assign_block(kw, whole, inner),
            }
        }
        Rule::safe_set_block => Item::SafeSet(constraint_block(kw, whole, inner)),
        Rule::input_constraints_block => Item::InputConstraints(constraint_block(kw, whole, inner)),
        Rule::disturbance_block => Item::Disturbance(constraint_block(kw, whole, inner)),
        other => unreachable!("the grammar has no item {other:?}"),
    }
}

fn ident_list(p: Pair<'_, Rule>) -> Vec<Ident> {
    p.into_inner().map(ident).collect()
}

fn assign_block<'a>(
    keyword: Span,
    whole: Span,
    inner: impl Iterator<Item = Pair<'a, Rule>>,
) -> AssignBlock {
    let entries = inner
        .filter(|p| p.as_rule() == Rule::assign)
        .map(|a| {
            let s = span(&a);
            let mut i = a.into_inner();
            Assign {
                key: ident(i.next().expect("grammar")),
                value: value(i.next().expect("grammar")),
                span: s,
            }
        })
        .collect();
    AssignBlock {
        keyword,
        entries,
        span: whole,
    }
}

fn constraint_block<'a>(
    keyword: Span,
    whole: Span,
    inner: impl Iterator<Item = Pair<'a, Rule>>,
) -> ConstraintBlock {
    let constraints = inner
        .filter(|p| p.as_rule() == Rule::constraint)
        .map(|c| {
            let mut operands = Vec::new();
            let mut cmps = Vec::new();
            for part in c.into_inner() {
                match part.as_rule() {
                    Rule::cmp => cmps.push(match part.as_str() {
                        "<=" | "≤" => Cmp::Le,
                        _ => Cmp::Ge,
                    }),
                    _ => operands.push(expr(part)),
                }
            }
            // Pest counts a trailing comment into the rule's span, so the
            // constraint's span is built from its operands instead.
            let span = operands
                .first()
                .map(|o: &Expr| o.span)
                .unwrap_or_default()
                .join(operands.last().map(|o| o.span).unwrap_or_default());
            Constraint {
                operands,
                cmps,
                span,
            }
        })
        .collect();
    ConstraintBlock {
        keyword,
        constraints,
        span: whole,
    }
}

fn value(p: Pair<'_, Rule>) -> Value {
    let s = span(&p);
    let inner = p.into_inner().next().expect("a value has one form");
    let kind = match inner.as_rule() {
        Rule::matrix => ValueKind::Matrix(
            inner
                .into_inner()
                .map(|row| {
                    let rs = span(&row);
                    (row.into_inner().map(expr).collect(), rs)
                })
                .collect(),
        ),
        Rule::vector => ValueKind::Vector(inner.into_inner().map(expr).collect()),
        Rule::diag => ValueKind::Diag(
            inner
                .into_inner()
                .filter(|p| p.as_rule() == Rule::expr)
                .map(expr)
                .collect(),
        ),
        _ => {
            // An expression's own span excludes any trailing comment.
            let e = expr(inner);
            return Value {
                span: e.span,
                kind: ValueKind::Expr(e),
            };
        }
    };
    Value { kind, span: s }
}

fn expr(p: Pair<'_, Rule>) -> Expr {
    let s = span(&p);
    match p.as_rule() {
        Rule::expr | Rule::term => {
            let mut inner = p.into_inner();
            let first = expr(inner.next().expect("grammar"));
            let mut rest = Vec::new();
            while let Some(op) = inner.next() {
                let rhs = expr(inner.next().expect("an operator is followed by an operand"));
                let op = match op.as_str() {
                    "+" => BinOp::Add,
                    "-" => BinOp::Sub,
                    "*" => BinOp::Mul,
                    _ => BinOp::Div,
                };
                rest.push((op, rhs));
            }
            match rest.last() {
                None => first,
                Some((_, last)) => Expr {
                    span: first.span.join(last.span),
                    kind: ExprKind::Chain(Box::new(first), rest),
                },
            }
        }
        Rule::factor => {
            let mut inner = p.into_inner();
            let first = inner.next().expect("grammar");
            if first.as_rule() == Rule::neg {
                let negative = first.as_str() == "-";
                let operand = expr(inner.next().expect("grammar"));
                let span = Span::from(first.as_span()).join(operand.span);
                if negative {
                    Expr {
                        kind: ExprKind::Neg(Box::new(operand)),
                        span,
                    }
                } else {
                    operand
                }
            } else {
                expr(first)
            }
        }
        Rule::power => {
            let mut inner = p.into_inner();
            let base = expr(inner.next().expect("grammar"));
            match inner.next() {
                Some(exp) => {
                    let exp = expr(exp);
                    let span = base.span.join(exp.span);
                    Expr {
                        kind: ExprKind::Pow(Box::new(base), Box::new(exp)),
                        span,
                    }
                }
                None => base,
            }
        }
        // The parentheses belong to the span, so `(x + 1)^2` is marked whole.
        Rule::paren => Expr {
            span: s,
            ..expr(p.into_inner().next().expect("grammar"))
        },
        Rule::call => {
            let mut inner = p.into_inner();
            let name = ident(inner.next().expect("grammar"));
            Expr {
                kind: ExprKind::Call(name, inner.map(expr).collect()),
                span: s,
            }
        }
        Rule::number => Expr {
            kind: ExprKind::Number(p.as_str().to_string()),
            span: s,
        },
        Rule::ident => Expr {
            kind: ExprKind::Name(p.as_str().to_string()),
            span: s,
        },
        other => unreachable!("the grammar has no expression {other:?}"),
    }
}

/// Describes a grammar rule the way a person would name it.
fn describe(rule: &Rule) -> Option<&'static str> {
    Some(match rule {
        Rule::EOI => "end of file",
        Rule::ident => "a name",
        Rule::number => "a number",
        Rule::expr | Rule::term | Rule::factor | Rule::power | Rule::paren | Rule::call => {
            "an expression"
        }
        Rule::neg => "an expression",
        Rule::add_op | Rule::mul_op => "an operator",
        Rule::cmp => "`<=` or `>=`",
        Rule::value | Rule::matrix | Rule::vector | Rule::diag => "a value",
        Rule::assign => "an entry `key = value`",
        Rule::constraint => "a constraint such as `x^2 + y^2 <= 1`",
        Rule::derivative => "an equation `x' = expression` (or `x+ = expression` in discrete time)",
        Rule::next_mark => "`'` (continuous time) or `+` (discrete time)",
        Rule::time_kind => "`continuous` or `discrete`",
        Rule::kw_polynomial => "`polynomial`",
        Rule::ident_list => "a list of names",
        Rule::kw_system
        | Rule::kw_states
        | Rule::kw_inputs
        | Rule::kw_const
        | Rule::kw_dynamics
        | Rule::kw_discretization
        | Rule::kw_safe_set
        | Rule::kw_input_constraints
        | Rule::kw_disturbance
        | Rule::kw_fixed_points
        | Rule::kw_mpc
        | Rule::kw_scenario => "a section keyword",
        _ => return None,
    })
}

fn syntax_error(source: &str, e: pest::error::Error<Rule>) -> Diagnostic {
    let pos = match e.location {
        pest::error::InputLocation::Pos(p) => p,
        pest::error::InputLocation::Span((s, _)) => s,
    };
    let mut expected: Vec<&str> = match &e.variant {
        pest::error::ErrorVariant::ParsingError { positives, .. } => {
            positives.iter().filter_map(describe).collect()
        }
        pest::error::ErrorVariant::CustomError { .. } => Vec::new(),
    };
    expected.sort_unstable();
    expected.dedup();
    let rest = &source[pos.min(source.len())..];
    // A name or number is quoted whole, not by its first character.
    let word_len = rest
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '.'))
        .unwrap_or(rest.len());
    let word = &rest[..word_len];
    let found = match rest.chars().next() {
        None => "the end of the file".to_string(),
        Some('\n') | Some('\r') => "the end of the line".to_string(),
        Some(_) if !word.is_empty() => format!("`{word}`"),
        Some(c) => format!("`{c}`"),
    };
    let message = match expected.as_slice() {
        [] => format!("unexpected {found}"),
        [one] => format!("expected {one}, found {found}"),
        many => format!(
            "expected {} or {}, found {found}",
            many[..many.len() - 1].join(", "),
            many[many.len() - 1]
        ),
    };
    let width = if word.is_empty() {
        rest.chars()
            .next()
            .map(|c| c.len_utf8())
            .unwrap_or(0)
            .min(rest.len())
    } else {
        word_len
    };
    let d = Diagnostic::new(Code::Syntax, message, Span::new(pos, pos + width), "here");
    if let Some(k) = nearest_keyword(word) {
        return d.hint(format!("did you mean `{k}`?"));
    }
    match syntax_hint(source, pos) {
        Some(h) => d.hint(h),
        None => d,
    }
}

/// Every keyword of the language.
const KEYWORDS: [&str; 16] = [
    "system",
    "states",
    "inputs",
    "const",
    "dynamics",
    "polynomial",
    "discretization",
    "safe_set",
    "input_constraints",
    "disturbance",
    "fixed_points",
    "mpc",
    "scenario",
    "diag",
    "continuous",
    "discrete",
];

/// The keyword a misspelled word most likely meant: at most two edits away
/// (one for words of four letters or fewer), and not the word itself.
fn nearest_keyword(word: &str) -> Option<&'static str> {
    if word.is_empty() || word.starts_with(|c: char| c.is_ascii_digit()) {
        return None;
    }
    let limit = if word.len() <= 4 { 1 } else { 2 };
    KEYWORDS
        .iter()
        .map(|k| (edit_distance(word, k), *k))
        .filter(|(d, _)| *d > 0 && *d <= limit)
        .min()
        .map(|(_, k)| k)
}

/// Levenshtein distance, with a transposition counting as one edit.
fn edit_distance(a: &str, b: &str) -> usize {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, v) in d[0].iter_mut().enumerate() {
        *v = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut v = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                v = v.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = v;
        }
    }
    d[a.len()][b.len()]
}

/// Hints for the mistakes people actually make.
fn syntax_hint(source: &str, pos: usize) -> Option<&'static str> {
    let rest = &source[pos.min(source.len())..];
    let line_start = source[..pos.min(source.len())]
        .rfind('\n')
        .map(|i| i + 1)
        .unwrap_or(0);
    let before = &source[line_start..pos.min(source.len())];
    if (rest.starts_with('<') || rest.starts_with('>')) && !rest[1..].starts_with('=') {
        return Some("strict comparisons are not part of the language; write `<=` or `>=`");
    }
    if rest.starts_with("==") || (rest.starts_with('=') && before.contains(['<', '>'])) {
        return Some(
            "constraints are inequalities; write `<=` or `>=` (an equality is two inequalities)",
        );
    }
    let opens = source[..pos.min(source.len())].matches('[').count();
    let closes = source[..pos.min(source.len())].matches(']').count();
    if opens > closes && (rest.is_empty() || rest.starts_with('\n') || rest.starts_with('}')) {
        return Some("a `[` is not closed; matrices are written `[[a, b], [c, d]]`");
    }
    if rest.starts_with('{') || before.trim_end().ends_with('}') {
        return Some("each section starts on its own line, e.g. `safe_set { ... }`");
    }
    if before.trim().is_empty() && rest.chars().next().is_some_and(|c| c.is_alphabetic()) {
        return Some(
            "a statement starts with one of: system, states, inputs, const, dynamics, discretization, \
             safe_set, input_constraints, disturbance, fixed_points, mpc, scenario",
        );
    }
    if rest.starts_with("**") {
        return Some("powers are written with `^`, e.g. `x^2`");
    }
    None
}

/// Pest reports where it gave up, which for an unclosed bracket is often a
/// line later and misleading. When parsing fails, an unmatched bracket is
/// the more useful report, at the bracket that was opened.
fn unbalanced_bracket(source: &str) -> Option<Diagnostic> {
    let mut stack: Vec<(char, usize)> = Vec::new();
    let mut in_comment = false;
    let mut prev = '\0';
    for (i, c) in source.char_indices() {
        if c == '\n' {
            in_comment = false;
        }
        if in_comment || c == '#' || (c == '/' && prev == '/') {
            in_comment = c != '\n';
            prev = c;
            continue;
        }
        prev = c;
        let close = match c {
            '(' | '[' | '{' => {
                stack.push((c, i));
                continue;
            }
            ')' => '(',
            ']' => '[',
            '}' => '{',
            _ => continue,
        };
        match stack.last() {
            Some(&(open, _)) if open == close => {
                stack.pop();
            }
            Some(&(open, at)) => return Some(unclosed(open, at)),
            None => {
                if c == '}'
                    && let Some(d) = section_without_brace(&source[..i])
                {
                    return Some(d);
                }
                return Some(
                    Diagnostic::new(
                        Code::Syntax,
                        format!("`{c}` closes nothing"),
                        Span::new(i, i + 1),
                        "no matching opening bracket",
                    )
                    .hint("remove it, or add the opening bracket it belongs to"),
                );
            }
        }
    }
    stack.last().map(|&(open, at)| unclosed(open, at))
}

/// The sections whose body is a `{ … }` block.
const BLOCK_SECTIONS: [&str; 8] = [
    "dynamics",
    "discretization",
    "safe_set",
    "input_constraints",
    "disturbance",
    "fixed_points",
    "mpc",
    "scenario",
];

/// A `}` that closes nothing most often ends a section whose `{` was left
/// out: the last section header before it (outside comments) with no `{`
/// on its line, reported at its keyword.
fn section_without_brace(before: &str) -> Option<Diagnostic> {
    let starts: Vec<usize> = std::iter::once(0)
        .chain(before.match_indices('\n').map(|(i, _)| i + 1))
        .collect();
    for (n, &start) in starts.iter().enumerate().rev() {
        let end = starts.get(n + 1).map_or(before.len(), |next| next - 1);
        let code = before[start..end].split('#').next().unwrap_or("");
        let trimmed = code.trim_start();
        let word: String = trimmed
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if !BLOCK_SECTIONS.contains(&word.as_str()) {
            continue;
        }
        if code.contains('{') {
            return None;
        }
        let at = start + (code.len() - trimmed.len());
        return Some(
            Diagnostic::new(
                Code::Syntax,
                format!("`{word}` is missing its `{{`"),
                Span::new(at, at + word.len()),
                "this section's body needs `{ … }`",
            )
            .hint(format!(
                "write `{} {{` and end the section with `}}`",
                code.trim()
            )),
        );
    }
    None
}

fn unclosed(open: char, at: usize) -> Diagnostic {
    let close = match open {
        '(' => ')',
        '[' => ']',
        _ => '}',
    };
    let hint = match open {
        '[' => "close it with `]`; matrices are written `[[a, b], [c, d]]`".to_string(),
        _ => format!("close it with `{close}`"),
    };
    Diagnostic::new(
        Code::Syntax,
        format!("this `{open}` is never closed"),
        Span::new(at, at + 1),
        format!("opened here, no matching `{close}`"),
    )
    .hint(hint)
}

#[cfg(test)]
mod keyword_tests {
    use super::*;

    #[test]
    fn misspelled_keywords_are_suggested() {
        assert_eq!(nearest_keyword("dynamcis"), Some("dynamics"));
        assert_eq!(nearest_keyword("safeset"), Some("safe_set"));
        assert_eq!(nearest_keyword("fixed_point"), Some("fixed_points"));
        assert_eq!(nearest_keyword("mcp"), Some("mpc"));
        assert_eq!(nearest_keyword("dynamics"), None, "not the word itself");
        assert_eq!(nearest_keyword("banana"), None);
        assert_eq!(nearest_keyword("x"), None);
    }
}

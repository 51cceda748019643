//! Sections and block entries: which sections a spec has, and the checked
//! `key = value` entries of each block.

use crate::ast::{Assign, AssignBlock, ConstraintBlock, Ident, Item, Spec};
use crate::diag::{Code, Diagnostic, Span};
use crate::expr::closest;

use super::Ctx;

/// The top-level sections of a spec, each found at most once (duplicates are
/// reported and ignored).
#[derive(Default)]
pub(crate) struct Sections<'s> {
    pub system: Option<&'s Item>,
    pub states: Option<&'s Item>,
    pub inputs: Option<&'s Item>,
    pub dynamics: Option<&'s Item>,
    pub discretization: Option<&'s AssignBlock>,
    pub safe_set: Option<&'s ConstraintBlock>,
    pub input_constraints: Option<&'s ConstraintBlock>,
    pub disturbance: Option<&'s ConstraintBlock>,
    pub fixed_points: Option<&'s AssignBlock>,
    pub mpc: Option<&'s AssignBlock>,
    /// Every `scenario NAME { … }`, in order.
    pub scenarios: Vec<(&'s Ident, &'s AssignBlock)>,
    /// The end of the file, where a missing section is reported.
    pub end: Span,
}

fn item_keyword(item: &Item) -> Span {
    match item {
        Item::System { keyword, .. }
        | Item::States { keyword, .. }
        | Item::Inputs { keyword, .. } => *keyword,
        Item::Const { name, .. } => name.span,
        Item::Dynamics { block, .. } => block.keyword,
        Item::PolyDynamics { keyword, .. } => *keyword,
        Item::Discretization(b) | Item::FixedPoints(b) | Item::Mpc(b) => b.keyword,
        Item::Scenario { block, .. } => block.keyword,
        Item::SafeSet(b) | Item::InputConstraints(b) | Item::Disturbance(b) => b.keyword,
    }
}

impl<'s> Sections<'s> {
    pub fn collect(cx: &mut Ctx<'_>, spec: &'s Spec) -> Self {
        let mut s = Sections {
            end: Span::new(cx.source.len(), cx.source.len()),
            ..Default::default()
        };
        for item in &spec.items {
            let kw = item_keyword(item);
            macro_rules! once {
                ($slot:expr, $value:expr, $name:literal, $kw:expr) => {{
                    match $slot {
                        Some(first) => {
                            let first_kw = $kw(first);
                            cx.error(
                                Diagnostic::new(
                                    Code::DuplicateSection,
                                    concat!("`", $name, "` is given twice"),
                                    kw,
                                    "second definition",
                                )
                                .label(first_kw, "first defined here")
                                .hint(concat!(
                                    "a spec has one `",
                                    $name,
                                    "` section; merge the two"
                                )),
                            );
                        }
                        None => $slot = Some($value),
                    }
                }};
            }
            match item {
                Item::System { .. } => once!(s.system, item, "system", item_keyword),
                Item::States { .. } => once!(s.states, item, "states", item_keyword),
                Item::Inputs { .. } => once!(s.inputs, item, "inputs", item_keyword),
                Item::Dynamics { .. } | Item::PolyDynamics { .. } => {
                    once!(s.dynamics, item, "dynamics", item_keyword)
                }
                Item::Discretization(b) => {
                    once!(s.discretization, b, "discretization", |b: &AssignBlock| b
                        .keyword)
                }
                Item::SafeSet(b) => {
                    once!(s.safe_set, b, "safe_set", |b: &ConstraintBlock| b.keyword)
                }
                Item::InputConstraints(b) => once!(
                    s.input_constraints,
                    b,
                    "input_constraints",
                    |b: &ConstraintBlock| b.keyword
                ),
                Item::Disturbance(b) => {
                    once!(s.disturbance, b, "disturbance", |b: &ConstraintBlock| b
                        .keyword)
                }
                Item::FixedPoints(b) => {
                    once!(s.fixed_points, b, "fixed_points", |b: &AssignBlock| b
                        .keyword)
                }
                Item::Mpc(b) => once!(s.mpc, b, "mpc", |b: &AssignBlock| b.keyword),
                Item::Scenario { name, block } => s.scenarios.push((name, block)),
                Item::Const { .. } => {}
            }
        }
        let missing: [(bool, &str, &str); 8] = [
            (s.system.is_none(), "system", "system my_plant"),
            (s.states.is_none(), "states", "states x, y"),
            (s.inputs.is_none(), "inputs", "inputs u"),
            (
                s.dynamics.is_none(),
                "dynamics",
                "dynamics continuous { A = [[..]], B = [[..]] }",
            ),
            (
                s.safe_set.is_none(),
                "safe_set",
                "safe_set { x^2 + y^2 <= 1 }",
            ),
            (
                s.input_constraints.is_none(),
                "input_constraints",
                "input_constraints { -1 <= u <= 1 }",
            ),
            (
                s.fixed_points.is_none(),
                "fixed_points",
                "fixed_points { origin = [0, 0] }",
            ),
            (
                s.mpc.is_none(),
                "mpc",
                "mpc { horizon = 10, goal = [0, 0] }",
            ),
        ];
        for (absent, name, example) in missing {
            if absent {
                cx.error(
                    Diagnostic::new(
                        Code::MissingSection,
                        format!("the spec has no `{name}` section"),
                        s.end,
                        "expected before the end of the file",
                    )
                    .hint(format!("add a section such as `{example}`")),
                );
            }
        }
        s
    }
}

/// The entries of one `key = value` block, checked against the keys the
/// block accepts: unknown and repeated keys are reported once each.
pub(crate) struct Entries<'s> {
    block: &'s AssignBlock,
    what: &'static str,
    entries: Vec<&'s Assign>,
    /// Keys that an unknown entry was probably meant to be; their absence
    /// is not reported again.
    suggested: Vec<&'static str>,
}

impl<'s> Entries<'s> {
    pub fn new(
        cx: &mut Ctx<'_>,
        block: &'s AssignBlock,
        what: &'static str,
        allowed: &[&'static str],
    ) -> Self {
        let mut entries: Vec<&Assign> = Vec::new();
        let mut suggested = Vec::new();
        for e in &block.entries {
            if !allowed.contains(&e.key.name.as_str()) {
                let mut d = Diagnostic::new(
                    Code::UnknownKey,
                    format!("`{}` has no entry `{}`", what, e.key.name),
                    e.key.span,
                    "unknown entry",
                );
                d = match closest(&e.key.name, allowed) {
                    Some(s) => {
                        suggested.push(s);
                        d.hint(format!(
                            "did you mean `{s}`? `{what}` accepts: {}",
                            allowed.join(", ")
                        ))
                    }
                    None => d.hint(format!("`{what}` accepts: {}", allowed.join(", "))),
                };
                cx.error(d);
            } else if let Some(first) = entries.iter().find(|f| f.key.name == e.key.name) {
                cx.error(
                    Diagnostic::new(
                        Code::DuplicateSection,
                        format!("`{}` is given twice in `{what}`", e.key.name),
                        e.key.span,
                        "second value",
                    )
                    .label(first.key.span, "first value"),
                );
            } else {
                entries.push(e);
            }
        }
        Entries {
            block,
            what,
            entries,
            suggested,
        }
    }

    pub fn get(&self, key: &str) -> Option<&'s Assign> {
        self.entries.iter().copied().find(|e| e.key.name == key)
    }

    /// The entry, or an error that it is missing.
    pub fn require(&self, cx: &mut Ctx<'_>, key: &str, example: &str) -> Option<&'s Assign> {
        let e = self.get(key);
        if e.is_none() && !self.suggested.contains(&key) {
            cx.error(
                Diagnostic::new(
                    Code::MissingSection,
                    format!("`{}` needs an entry `{key}`", self.what),
                    self.block.keyword,
                    format!("this block has no `{key}`"),
                )
                .hint(format!("add `{example}`")),
            );
        }
        e
    }
}

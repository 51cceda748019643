//! Names: the system, states, inputs and constants, checked for duplicates
//! and reserved words, and the system's name for what it becomes in
//! generated code ([`crate::naming`]); constants are evaluated in source
//! order.

use std::collections::BTreeMap;

use crate::ast::{Ident, Item, Spec};
use crate::diag::{Code, Diagnostic, Span};
use crate::expr::{BUILTIN_CONSTANTS, FUNCTIONS, Scope};

use super::blocks::Sections;
use super::{Ctx, Names};

/// Names that cannot be given to a state, input or constant.
const RESERVED: &[&str] = &["diag"];

pub(crate) fn resolve(cx: &mut Ctx<'_>, spec: &Spec, s: &Sections<'_>) -> Option<Names> {
    let mut seen: BTreeMap<String, (Span, &'static str)> = BTreeMap::new();
    let mut declare = |cx: &mut Ctx<'_>, id: &Ident, what: &'static str| -> bool {
        if FUNCTIONS.contains(&id.name.as_str())
            || RESERVED.contains(&id.name.as_str())
            || BUILTIN_CONSTANTS.iter().any(|(k, _)| *k == id.name)
        {
            cx.error(
                Diagnostic::new(
                    Code::ReservedName,
                    format!("`{}` is a built-in name", id.name),
                    id.span,
                    "reserved",
                )
                .hint("choose another name"),
            );
            return false;
        }
        if let Some((first, kind)) = seen.get(&id.name) {
            cx.error(
                Diagnostic::new(
                    Code::DuplicateName,
                    format!("`{}` is defined twice", id.name),
                    id.span,
                    format!("defined again as {what}"),
                )
                .label(*first, format!("first defined as {kind}"))
                .hint("states, inputs and constants share one namespace"),
            );
            return false;
        }
        seen.insert(id.name.clone(), (id.span, what));
        true
    };

    let system = match s.system {
        Some(Item::System { name, .. }) => match crate::naming::system_name_problem(&name.name) {
            None => Some(name.name.clone()),
            Some(why) => {
                cx.error(
                    Diagnostic::new(
                        Code::SystemName,
                        format!("`{}` cannot name the generated controller: {why}", name.name),
                        name.span,
                        "the system's name",
                    )
                    .hint(
                        "start the name with a letter, and pick one the generated code does not use \
                         (e.g. `plant`)",
                    ),
                );
                None
            }
        },
        _ => None,
    };
    let mut list =
        |cx: &mut Ctx<'_>, item: Option<&Item>, what: &'static str| -> Option<Vec<String>> {
            let names = match item {
                Some(Item::States { names, .. }) | Some(Item::Inputs { names, .. }) => names,
                _ => return None,
            };
            let mut ok = true;
            for id in names {
                ok &= declare(cx, id, what);
            }
            ok.then(|| names.iter().map(|i| i.name.clone()).collect())
        };
    let states = list(cx, s.states, "a state");
    let inputs = list(cx, s.inputs, "an input");

    let mut kinds: BTreeMap<String, &'static str> = BTreeMap::new();
    for n in states.iter().flatten() {
        kinds.insert(n.clone(), "a state");
    }
    for n in inputs.iter().flatten() {
        kinds.insert(n.clone(), "an input");
    }

    // Constants may use earlier constants but no state or input.
    let mut consts = BTreeMap::new();
    let mut consts_ok = true;
    for item in &spec.items {
        if let Item::Const { name, value } = item {
            if !declare(cx, name, "a constant") {
                consts_ok = false;
                continue;
            }
            match Scope::constants(&consts, &kinds).number(value) {
                Ok(v) => {
                    consts.insert(name.name.clone(), v);
                }
                Err(d) => {
                    cx.error(d);
                    consts_ok = false;
                }
            }
        }
    }

    Some(Names {
        system: system?,
        states: states?,
        inputs: inputs?,
        consts,
        kinds,
    })
    .filter(|_| consts_ok)
}

//! Pass 2, `validate`: the syntax tree to the typed [`Problem`], collecting
//! every error before failing.
//!
//! The sub-passes run in dependency order. A sub-pass whose inputs failed is
//! skipped rather than run on guesses, so one mistake gives one error and not
//! a cascade.

mod auto;
mod auto_poly;
mod blocks;
mod checked;
mod discretization;
mod disturbance;
mod dynamics;
mod equilibria;
mod goals;
mod mpc;
mod names;
mod points;
mod polynomial_dynamics;
mod sets;
mod values;

use std::collections::BTreeMap;

use crate::ast::Spec;
use crate::diag::{Diagnostic, Span};
use crate::expr::Scope;
use crate::problem::{FORMAT_VERSION, Problem, SourceMap};

pub use disturbance::MAX_ROBUST_SAFE_SET_DEGREE;
pub use dynamics::MAX_DT_RATE;
pub use polynomial_dynamics::MAX_DYNAMICS_DEGREE;
pub use sets::MAX_SAFE_SET_DEGREE;

/// The largest horizon accepted; longer ones are almost certainly a typo and
/// would make the online problem too large for any embedded target.
pub const MAX_HORIZON: usize = 10_000;

/// The error collector shared by the sub-passes.
pub(crate) struct Ctx<'a> {
    pub source: &'a str,
    pub errors: Vec<Diagnostic>,
    /// `auto` grid points left out, with why (polynomial dynamics).
    pub skipped: Vec<(String, String)>,
}

impl Ctx<'_> {
    pub fn error(&mut self, d: Diagnostic) {
        self.errors.push(d);
    }

    /// Records the error of a fallible step and turns it into `None`.
    pub fn ok<T>(&mut self, r: Result<T, Diagnostic>) -> Option<T> {
        r.map_err(|d| self.error(d)).ok()
    }

    /// The source text of a span.
    pub fn text(&self, span: Span) -> &str {
        &self.source[span.start.min(self.source.len())..span.end.min(self.source.len())]
    }
}

/// What the name pass learned: the names and constants every later pass
/// resolves against.
pub(crate) struct Names {
    pub system: String,
    pub states: Vec<String>,
    pub inputs: Vec<String>,
    pub consts: BTreeMap<String, f64>,
    /// Names that are defined but not usable everywhere, with what they are.
    pub kinds: BTreeMap<String, &'static str>,
}

impl Names {
    /// A scope where only constants are allowed.
    pub fn constant_scope(&self) -> Scope {
        Scope::constants(&self.consts, &self.kinds)
    }

    /// A scope for polynomials in the states.
    pub fn state_scope(&self) -> Scope {
        let mut s = Scope::constants(&self.consts, &self.kinds);
        s.vars = self.states.clone();
        s.var_kind = "state";
        s.rule = "the safe set must be polynomial in the states";
        s
    }

    /// A scope for linear expressions in the inputs.
    pub fn input_scope(&self) -> Scope {
        let mut s = Scope::constants(&self.consts, &self.kinds);
        s.vars = self.inputs.clone();
        s.var_kind = "input";
        s.rule = "input constraints must be linear in the inputs";
        s
    }
}

/// Validates a parsed spec. `sha256` is the digest of the spec's bytes.
pub fn validate(spec: &Spec, source: &str, sha256: String) -> Result<Problem, Vec<Diagnostic>> {
    let mut cx = Ctx {
        source,
        errors: Vec::new(),
        skipped: Vec::new(),
    };
    let sections = blocks::Sections::collect(&mut cx, spec);
    let names = names::resolve(&mut cx, spec, &sections);

    let problem = names.and_then(|names| {
        let dynamics = dynamics::check(&mut cx, &names, &sections);
        let safe_set = sets::safe_set(&mut cx, &names, &sections);
        let bounds = sets::input_constraints(&mut cx, &names, &sections);
        let disturbance = disturbance::disturbance(&mut cx, &names, &sections, safe_set.as_deref());
        let fixed_points = match (&dynamics, &safe_set, &bounds) {
            (Some(d), Some(s), Some(b)) => {
                points::fixed_points(&mut cx, &names, &sections, d, s, b)
            }
            _ => None,
        };
        let mpc = mpc::mpc(
            &mut cx,
            &names,
            &sections,
            dynamics.as_ref(),
            safe_set.as_deref(),
            bounds.as_ref(),
            fixed_points.as_deref(),
        );
        let scenarios = mpc.as_ref().and_then(|m| {
            mpc::scenarios(
                &mut cx,
                &names,
                &sections,
                safe_set.as_deref().unwrap_or(&[]),
                m,
            )
        });
        let (dynamics, safe_set, bounds, disturbance) =
            (dynamics?, safe_set?, bounds?, disturbance?);
        Some(Problem {
            format_version: FORMAT_VERSION,
            name: names.system,
            spec_sha256: sha256,
            states: names.states,
            inputs: names.inputs,
            constants: names.consts,
            dynamics: dynamics.dynamics,
            discretization: dynamics.discretization,
            discrete: dynamics.discrete,
            polynomial: dynamics.polynomial,
            safe_set,
            input_bounds: bounds.bounds,
            input_rows: bounds.rows,
            disturbance,
            fixed_points: fixed_points?,
            mpc: mpc?,
            scenarios: scenarios?,
            source: SourceMap::default(),
            auto_skipped: Vec::new(),
        })
    });
    let skipped = std::mem::take(&mut cx.skipped);
    let problem = problem.map(|mut p| {
        p.source = source_map(&sections, &p, source);
        p.auto_skipped = skipped;
        p
    });

    if cx.errors.is_empty() {
        // Every sub-pass that produced nothing also reported why, so a
        // missing model with no errors would be a bug in the validator.
        problem.ok_or_else(|| vec![internal()])
    } else {
        cx.errors.sort_by_key(|d| (d.span().start, d.code));
        Err(cx.errors)
    }
}

/// The spans the passes after validation report on. The file name is set
/// by the front door, which knows it.
fn source_map(s: &blocks::Sections<'_>, p: &Problem, source: &str) -> SourceMap {
    fn entry<'a>(
        block: Option<&'a crate::ast::AssignBlock>,
        key: &str,
    ) -> Option<&'a crate::ast::Assign> {
        block.and_then(|b| b.entries.iter().find(|e| e.key.name == key))
    }
    let fixed_points = p
        .fixed_points
        .iter()
        .map(|f| {
            let key = if f.auto { "auto" } else { f.name.as_str() };
            entry(s.fixed_points, key)
                .map(|e| e.span)
                .or(s.fixed_points.map(|b| b.keyword))
                .unwrap_or_default()
        })
        .collect();
    SourceMap {
        file: String::new(),
        text: source.into(),
        fixed_points,
        disturbance: s.disturbance.map(|b| b.keyword),
        input_constraints: s.input_constraints.map(|b| b.keyword),
        safe_set: s.safe_set.map(|b| b.keyword),
        dt: entry(s.discretization, "dt").map(|e| e.value.span),
        horizon: entry(s.mpc, "horizon").map(|e| e.value.span),
    }
}

fn internal() -> Diagnostic {
    Diagnostic::new(
        crate::diag::Code::Syntax,
        "internal error: validation failed without a diagnostic",
        Span::default(),
        "please report this",
    )
}

//! `include/<system>_controller.h`: the C declarations of the `c_api`
//! module, documented like the Rust API. Plain text (C has no token
//! formatter here), written in a fixed order from the lowered data only,
//! so it is deterministic. C99 and C++ both read it.

use mpcbf_runtime::ffi::{CSettings, CStepInfo};

use super::c_api::{STORAGE_ALIGN, prefix, storage_size};
use crate::display::{num, vec};
use crate::lower::Lowered;

/// The header's path inside a generated crate (or `OUT_DIR`).
pub fn path(l: &Lowered) -> String {
    format!("include/{}_controller.h", prefix(&l.name))
}

/// The step outcomes and API errors, as `(suffix, value, meaning)`; the
/// values are `mpcbf_runtime::ffi::CStatus`'s. Code 5 is the lab's
/// horizon-only baseline, which firmware never returns.
const STATUSES: &[(&str, i32, &str)] = &[
    (
        "OK",
        0,
        "Done (init, reset, plan, info, settings, model step).",
    ),
    (
        "OPTIMAL",
        1,
        "A new plan was verified on the exact model and its first input applied. Certified.",
    ),
    (
        "FALLBACK",
        2,
        "No new plan verified: the previous plan, shifted with the terminal set's law (Theorem 1). Certified.",
    ),
    (
        "BACKUP_LAW",
        3,
        "No plan, but the state is in a terminal set: its local law. Certified.",
    ),
    (
        "FOLLOWER",
        4,
        "The route follower's own verified plan, keeping its arrival bound. Certified.",
    ),
    (
        "NOT_CERTIFIED",
        6,
        "No verified plan exists: a best-effort input within the input bounds. NOT certified.",
    ),
    (
        "INVALID_STATE",
        7,
        "The state or reference held NaN or infinity: the middle of the input box was written. NOT certified.",
    ),
    (
        "NULL_POINTER",
        16,
        "A required pointer was null; nothing was read or written.",
    ),
    (
        "MISALIGNED",
        17,
        "A pointer was misaligned (storage: STORAGE_ALIGN; arrays: double).",
    ),
    (
        "NOT_INITIALIZED",
        18,
        "The storage was not initialized by init, or was moved or copied after it.",
    ),
    (
        "INVALID_SETTINGS",
        19,
        "A setting was out of its documented range; nothing changed.",
    ),
    (
        "NO_PLAN",
        20,
        "No verified plan to read (before the first certified step, or after a reset).",
    ),
    (
        "UNKNOWN_GOAL",
        21,
        "set_goal named a goal the controller does not have; it keeps its goal.",
    ),
    (
        "INVALID_REFERENCE",
        22,
        "set_reference got NaN or infinity; the controller keeps what it tracked.",
    ),
];

/// The header's text.
pub fn header(l: &Lowered, spec_label: &str) -> String {
    let p = prefix(&l.name);
    let up = p.to_ascii_uppercase();
    let d = l.dims;
    let mut h = String::new();
    line(
        &mut h,
        &format!("/* {} */", super::generated_marker(spec_label)),
    );
    line(&mut h, &format!("/* spec sha256: {} */", l.spec_sha256));
    line(&mut h, "/**");
    line(&mut h, &format!(" * @file {p}_controller.h"));
    line(
        &mut h,
        &format!(
            " * The `{}` MPCBF controller, callable from C99 and C++. The library is",
            l.name
        ),
    );
    line(
        &mut h,
        " * the generated crate built as a static library (docs/codegen.md, \"C API\").",
    );
    line(&mut h, " *");
    line(
        &mut h,
        &format!(
            " * States ({}, in this order): {}.",
            d.nx,
            l.states.join(", ")
        ),
    );
    line(&mut h, &format!(" * Inputs ({}, in this order):", d.nu));
    for (i, name) in l.inputs.iter().enumerate() {
        line(
            &mut h,
            &format!(
                " *   {name} in [{}, {}]",
                num(l.u_lower[i]),
                num(l.u_upper[i])
            ),
        );
    }
    line(
        &mut h,
        &format!(
            " * Values are in the spec's units; the model is {}.",
            l.discretization
        ),
    );
    line(
        &mut h,
        &format!(
            " * Horizon {}, {} certified terminal set(s), goal {}.",
            d.horizon,
            d.n_sets,
            vec(&l.cost.goal)
        ),
    );
    certified_problem(&mut h, l, &p);
    line(&mut h, " *");
    for s in [
        " * Use: place a controller (statically, or anywhere aligned and unmoved),",
        &format!(" * call {p}_init once, then {p}_step (or {p}_filter) every control period."),
        " * The step path does not allocate, cannot panic (proven by a link check) and",
        " * does bounded work. Calls on one controller must not overlap; separate",
        " * controllers are independent. A controller must not be copied or moved",
        " * after init (a moved one reports NOT_INITIALIZED until initialized again).",
        " * Arrays may overlap: inputs are read before outputs are written.",
        " */",
    ] {
        line(&mut h, s);
    }
    line(&mut h, &format!("#ifndef {up}_CONTROLLER_H"));
    line(&mut h, &format!("#define {up}_CONTROLLER_H"));
    line(&mut h, "");
    line(&mut h, "#include <stddef.h>");
    line(&mut h, "#include <stdint.h>");
    line(&mut h, "");
    line(&mut h, "#ifdef __cplusplus");
    line(&mut h, "extern \"C\" {");
    line(&mut h, "#endif");
    line(&mut h, "");
    defines(&mut h, l, &p, &up);
    line(&mut h, "");
    line(
        &mut h,
        "/** What a call did. A step returns OPTIMAL..INVALID_STATE; other calls OK or an error. */",
    );
    line(&mut h, &format!("typedef enum {p}_status {{"));
    for (i, (name, value, doc)) in STATUSES.iter().enumerate() {
        let comma = if i + 1 < STATUSES.len() { "," } else { "" };
        line(&mut h, &format!("    /** {doc} */"));
        line(&mut h, &format!("    {up}_{name} = {value}{comma}"));
    }
    line(&mut h, &format!("}} {p}_status;"));
    line(&mut h, "");
    line(
        &mut h,
        "/** Whether a step's input is certified safe: OPTIMAL, FALLBACK, BACKUP_LAW or FOLLOWER. */",
    );
    line(
        &mut h,
        &format!(
            "#define {up}_STATUS_IS_CERTIFIED(s) ((s) >= {up}_OPTIMAL && (s) <= {up}_FOLLOWER)"
        ),
    );
    line(&mut h, "");
    structs(&mut h, &p, &up);
    functions(&mut h, &p, &up, l.field.is_some());
    line(&mut h, "#ifdef __cplusplus");
    line(&mut h, "}");
    line(&mut h, "#endif");
    line(&mut h, "");
    line(&mut h, &format!("#endif /* {up}_CONTROLLER_H */"));
    h
}

/// The dimensions, the storage's size and alignment, the spec's hash and
/// the generator's version as macros, for prefix `p` and macro prefix `up`.
/// What the certificate covers, as it has it, so that a C program needs
/// no retyping of the spec: the safe set's rows (with their spec lines),
/// the input rows, and the disturbance box with the sampling gap's share.
fn certified_problem(h: &mut String, l: &Lowered, p: &str) {
    line(h, " *");
    line(
        h,
        &format!(
            " * Safe set ({} row(s), each g_i(x) >= 0 in this order; {p}_safe_margin gives them):",
            l.safe.len()
        ),
    );
    for c in &l.safe {
        line(h, &format!(" *   line {}: {}", c.line, c.source));
        // The row with every constant resolved, as the certificate has it.
        let mut g = mpcbf_dsl::Polynomial::zero(l.dims.nx);
        for (coef, powers) in c.g.terms() {
            let powers = powers.iter().map(|&e| u32::from(e)).collect();
            g.add_term(mpcbf_dsl::Monomial(powers), coef);
        }
        line(h, &format!(" *     g(x) = {}", g.display(&l.states)));
    }
    let nu = l.dims.nu;
    if !l.input_rows_rhs.is_empty() {
        line(h, " * Input rows (a . u <= b):");
        for (a, b) in l.input_rows.chunks(nu).zip(&l.input_rows_rhs) {
            line(h, &format!(" *   {} . u <= {}", vec(a), num(*b)));
        }
    }
    match &l.tube {
        None => line(
            h,
            " * Disturbance: none; the certificate covers the model itself.",
        ),
        Some(t) => {
            line(
                h,
                &format!(
                    " * Disturbance: |w_i| <= {} per state (x+ = f(x, u) + w); plans are tightened by its tube.",
                    vec(&t.half_width)
                ),
            );
            if let Some((gap, segment)) = &t.sampling {
                line(
                    h,
                    &format!(
                        " *   plant = continuous: the sampling gap {} is part of w, and the path between samples keeps {} from the edge.",
                        vec(gap),
                        vec(segment)
                    ),
                );
            }
        }
    }
}

fn defines(h: &mut String, l: &Lowered, p: &str, up: &str) {
    let d = l.dims;
    let define = |h: &mut String, name: &str, value: &str, doc: &str| {
        h.push_str(&format!("/** {doc} */\n#define {up}_{name} {value}\n"));
    };
    define(h, "NX", &d.nx.to_string(), "States.");
    define(h, "NU", &d.nu.to_string(), "Inputs.");
    define(
        h,
        "HORIZON",
        &d.horizon.to_string(),
        "Prediction horizon N.",
    );
    define(
        h,
        "N_SAFE",
        &d.n_safe.to_string(),
        "Rows of the safe set g_i(x) >= 0 (the margins safe_margin writes).",
    );
    define(
        h,
        "N_SETS",
        &d.n_sets.to_string(),
        "Certified terminal sets (islands).",
    );
    define(
        h,
        "PLAN_STATES_LEN",
        &((d.horizon + 1) * d.nx).to_string(),
        "Doubles of a plan's states x_0..x_N.",
    );
    define(
        h,
        "PLAN_INPUTS_LEN",
        &(d.horizon * d.nu).to_string(),
        "Doubles of a plan's inputs u_0..u_{N-1}.",
    );
    // The goals set_goal takes: the spec's `goal` is 0, then `mpc.goals`.
    let goals: Vec<&str> = match (&l.goals, &l.goal_fixed_point) {
        (g, _) if !g.is_empty() => g.iter().map(String::as_str).collect(),
        (_, Some(g)) => vec![g.as_str()],
        _ => Vec::new(),
    };
    define(
        h,
        "N_GOALS",
        &goals.len().max(1).to_string(),
        "Goals set_goal takes (0: the spec's goal).",
    );
    for (i, g) in goals.iter().enumerate() {
        define(
            h,
            &super::goals::handle_name(g),
            &i.to_string(),
            &format!("Goal `{g}` for set_goal."),
        );
    }
    define(
        h,
        "STORAGE_SIZE",
        &storage_size(l).to_string(),
        &format!(
            "Bytes reserved for a controller's storage: the library's slot rounded up to 64 bytes, \
             so {p}_storage_size() (the bytes it uses) may be smaller; the library's build checks that it fits."
        ),
    );
    define(
        h,
        "STORAGE_ALIGN",
        &STORAGE_ALIGN.to_string(),
        "Alignment of a controller's storage.",
    );
    define(
        h,
        "SPEC_SHA256",
        &format!("\"{}\"", l.spec_sha256),
        &format!("SHA-256 of the spec; {p}_spec_sha256() returns the library's."),
    );
    define(
        h,
        "VERSION",
        &format!("\"{}\"", super::GENERATOR_VERSION),
        &format!("mpcbf-gen version; {p}_version() returns the library's."),
    );
}

/// The settings, step info and storage types, with the checks that their
/// layout is the library's, for prefix `p` and macro prefix `up`.
fn structs(h: &mut String, p: &str, up: &str) {
    for s in [
        format!(
            "/** Controller settings; {p}_default_settings fills the defaults. Flags: 0 off, nonzero on. */"
        ),
        format!("typedef struct {p}_settings {{"),
        "    /** Interior-point iterations per subproblem, at most: 1 to 1000 (default 40). */"
            .into(),
        "    uint32_t max_iter;".into(),
        "    /** Sequential-convex rounds per terminal set: 1 to 100 (default 2). */".into(),
        "    uint32_t scp_iters;".into(),
        "    /** Relative residual tolerance, in (0, 1) (default 1e-8). */".into(),
        "    double tol;".into(),
        "    /** Duality-gap tolerance, in (0, 1) (default 1e-7). */".into(),
        "    double gap_tol;".into(),
        "    /** Safe-set tightening in the subproblems, >= 0 (default 1e-6). */".into(),
        "    double safe_margin;".into(),
        "    /** Terminal-set tightening in the subproblems, >= 0 (default 1e-5). */".into(),
        "    double terminal_margin;".into(),
        "    /** Filter-mode input regularization, >= 0 (default 1e-4). */".into(),
        "    double filter_regularization;".into(),
        "    /** Separate primal and dual step lengths on cold starts (default on). */".into(),
        "    uint8_t split_cold;".into(),
        format!("}} {p}_settings;"),
        String::new(),
        "/** What the last step did, beyond its status; -1 means none. */".into(),
        format!("typedef struct {p}_step_info {{"),
        "    /** NOT_CERTIFIED: the best-effort plan's least terminal violation; else 0. */".into(),
        "    double terminal_violation;".into(),
        "    /** The last step's status (OK before the first step or after a reset). */".into(),
        format!("    {p}_status status;"),
        "    /** The terminal set of the applied plan or law, or -1. */".into(),
        "    int32_t set;".into(),
        "    /** Interior-point iterations of the step, over all subproblems. */".into(),
        "    uint32_t iterations;".into(),
        "    /** Convex subproblems the step solved. */".into(),
        "    uint32_t subproblems;".into(),
        "    /** FALLBACK: steps since the last solve; else 0. */".into(),
        "    uint32_t steps_since_solve;".into(),
        "    /** The island the costs tracked on the route, or -1 for the goal. */".into(),
        "    int32_t waypoint;".into(),
        "    /** Proven bound on the steps left to the goal, or -1. */".into(),
        "    int32_t arrival;".into(),
        "    /** 1 when the certificate holds for every disturbance in the declared bound. */"
            .into(),
        "    uint8_t robust;".into(),
        format!("}} {p}_step_info;"),
        String::new(),
        "/** A controller's storage: opaque, STORAGE_SIZE bytes aligned for double and pointers. */"
            .to_string(),
        format!("typedef union {p}_controller {{"),
        "    double align_double_;".into(),
        "    void *align_pointer_;".into(),
        "    uint64_t align_u64_;".into(),
        format!("    unsigned char bytes_[{up}_STORAGE_SIZE];"),
        format!("}} {p}_controller;"),
        String::new(),
        "/* The library's layouts, checked by the compiler that reads this header. */".into(),
        format!(
            "typedef char {p}_settings_layout_check_[sizeof({p}_settings) == {} ? 1 : -1];",
            core::mem::size_of::<CSettings>()
        ),
        format!(
            "typedef char {p}_step_info_layout_check_[sizeof({p}_step_info) == {} ? 1 : -1];",
            core::mem::size_of::<CStepInfo>()
        ),
        String::new(),
    ] {
        line(h, &s);
    }
}

/// Appends `s` and a newline.
fn line(h: &mut String, s: &str) {
    h.push_str(s);
    h.push('\n');
}

/// Appends a function declaration with its doc comment.
fn fun(h: &mut String, doc: &[&str], decl: String) {
    h.push_str("/**\n");
    for d in doc {
        h.push_str(&format!(" * {d}\n"));
    }
    h.push_str(" */\n");
    h.push_str(&decl);
    h.push_str("\n\n");
}

/// The header's function declarations, each with what it does and
/// returns, for prefix `p` (`linear2d`) and macro prefix `up`.
/// The declarations of `set_goal`, `set_reference` and `clear_reference`.
fn steering_functions(h: &mut String, p: &str, up: &str) {
    fun(
        h,
        &[
            "Sends the controller to goal `goal` (a GOAL_ constant): from the next step its",
            "routes, arrival bound and stage costs serve that goal; safety does not depend",
            "on the goal. Returns OK, UNKNOWN_GOAL (nothing changed) or an API error.",
        ],
        format!("{p}_status {p}_set_goal({p}_controller *c, int goal);"),
    );
    fun(
        h,
        &[
            "Makes the stage costs track a reference instead of the goal: states",
            "x_ref_0..x_ref_N (PLAN_STATES_LEN doubles) and inputs u_ref_0..u_ref_{N-1}",
            "(PLAN_INPUTS_LEN doubles), copied in; call it before each step to move it",
            "along. Plans still end in a certified set and are verified, so the state",
            "follows the reference only as far as safety allows. Returns OK,",
            "INVALID_REFERENCE (NaN or infinity; nothing changed) or an API error.",
        ],
        format!(
            "{p}_status {p}_set_reference({p}_controller *c, const double x_ref[{up}_PLAN_STATES_LEN],\n    const double u_ref[{up}_PLAN_INPUTS_LEN]);"
        ),
    );
    fun(
        h,
        &["Goes back to tracking the goal after set_reference. Returns OK or an API error."],
        format!("{p}_status {p}_clear_reference({p}_controller *c);"),
    );
}

fn functions(h: &mut String, p: &str, up: &str, has_field: bool) {
    fun(
        h,
        &["Bytes the library's storage takes (at most STORAGE_SIZE)."],
        format!("size_t {p}_storage_size(void);"),
    );
    fun(
        h,
        &["Alignment the library's storage needs (at most STORAGE_ALIGN)."],
        format!("size_t {p}_storage_align(void);"),
    );
    fun(
        h,
        &[
            "The spec's SHA-256 the library was generated from, hex, NUL-terminated;",
            "compare it with SPEC_SHA256 to catch a header from another build.",
        ],
        format!("const char *{p}_spec_sha256(void);"),
    );
    fun(
        h,
        &["The library's mpcbf-gen version, NUL-terminated."],
        format!("const char *{p}_version(void);"),
    );
    fun(
        h,
        &["Writes the default settings to `out`. Returns OK, NULL_POINTER or MISALIGNED."],
        format!("{p}_status {p}_default_settings({p}_settings *out);"),
    );
    fun(
        h,
        &[
            "Builds a controller in `c` with `settings` (NULL: the defaults); needed once",
            "before any other call on `c`, and again to start over with new settings.",
            "Returns OK, NULL_POINTER, MISALIGNED or INVALID_SETTINGS.",
        ],
        format!("{p}_status {p}_init({p}_controller *c, const {p}_settings *settings);"),
    );
    fun(
        h,
        &[
            "One control step (MPCBF, eq. 9): reads the state `x` (NX doubles) and writes",
            "the input to apply to `u_out` (NU doubles). Returns a step outcome; the",
            "input is certified safe when STATUS_IS_CERTIFIED holds. An API error",
            "(NULL_POINTER, MISALIGNED, NOT_INITIALIZED) writes nothing.",
        ],
        format!(
            "{p}_status {p}_step({p}_controller *c, const double x[{up}_NX], double u_out[{up}_NU]);"
        ),
    );
    fun(
        h,
        &[
            "One safety-filter step (eq. 10): the verified input closest to `u_ref`",
            "(NU doubles). Returns as step does.",
        ],
        format!(
            "{p}_status {p}_filter({p}_controller *c, const double x[{up}_NX], const double u_ref[{up}_NU],\n    double u_out[{up}_NU]);"
        ),
    );
    fun(
        h,
        &["Forgets the plan and the previous input. Returns OK or an API error."],
        format!("{p}_status {p}_reset({p}_controller *c);"),
    );
    fun(
        h,
        &[
            "Copies the current verified plan: predicted states x_0..x_N (PLAN_STATES_LEN",
            "doubles, state by state), inputs u_0..u_{N-1} (PLAN_INPUTS_LEN doubles) and the",
            "terminal set x_N lies in (UINT32_MAX for a horizon-only plan). Each output may",
            "be NULL. Returns OK, NO_PLAN or an API error.",
        ],
        format!(
            "{p}_status {p}_plan(const {p}_controller *c, double states[{up}_PLAN_STATES_LEN],\n    double inputs[{up}_PLAN_INPUTS_LEN], uint32_t *set);"
        ),
    );
    steering_functions(h, p, up);
    fun(
        h,
        &["Writes what the last step did to `out`. Returns OK or an API error."],
        format!("{p}_status {p}_info(const {p}_controller *c, {p}_step_info *out);"),
    );
    fun(
        h,
        &[
            "One step of the exact discretized model every plan is verified on:",
            "x_next = f(x, u), for simulations and tests. Returns OK or an API error.",
        ],
        format!(
            "{p}_status {p}_model_step(const double x[{up}_NX], const double u[{up}_NU], double x_next[{up}_NX]);"
        ),
    );
    if has_field {
        fun(
            h,
            &[
                "The continuous-time field x_dot = f(x) + g(x) u as the spec writes it: the",
                "plant that plant = continuous certifies, for simulating it (integrate it with u",
                "held over each dt) and for tests. Returns OK or an API error.",
            ],
            format!(
                "{p}_status {p}_field(const double x[{up}_NX], const double u[{up}_NU], double x_dot[{up}_NX]);"
            ),
        );
    }
    fun(
        h,
        &[
            "Each safe-set row's margin g_i(x) at the state `x` (NX doubles) into `margins`",
            "(N_SAFE doubles) and the least of them into `least`: the state is safe when",
            "every margin is at least 0. Either output may be NULL. Returns OK,",
            "INVALID_STATE (NaN or infinity in `x`; nothing written) or an API error.",
        ],
        format!(
            "{p}_status {p}_safe_margin(const double x[{up}_NX], double margins[{up}_N_SAFE], double *least);"
        ),
    );
    fun(
        h,
        &[
            "The name of a status code without the prefix (\"OPTIMAL\", \"NULL_POINTER\", ...),",
            "a static string; \"UNKNOWN\" for a code that is no status. Takes an int, so any",
            "value is safe to pass.",
        ],
        format!("const char *{p}_status_name(int status);"),
    );
}

#[cfg(test)]
mod tests {
    /// The header's status names and codes are the runtime's, which
    /// `status_name` returns.
    #[test]
    fn status_names_are_the_runtimes() {
        assert_eq!(
            super::STATUSES.len(),
            mpcbf_runtime::ffi::CStatus::NAMED.len()
        );
        for (name, code, _) in super::STATUSES {
            let s = mpcbf_runtime::ffi::CStatus::from_code(*code).expect("a status");
            assert_eq!(s.name().to_str().unwrap(), *name);
        }
    }
}

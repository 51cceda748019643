//! What a system's name becomes in generated code, and which names cannot
//! become anything: the contract between validation (which refuses a name
//! that would break the generated crate) and `mpcbf-codegen`'s emitter
//! (which uses these functions, so the two cannot disagree).

/// `linear2d` → `Linear2d`, `double_integrator` → `DoubleIntegrator`: the
/// type of the generated `Model`. Underscores and dashes start a new word
/// and are dropped; a name that would start with a digit gets an `M`.
pub fn type_name(system: &str) -> String {
    let mut out = String::new();
    let mut upper = true;
    for c in system.chars() {
        if c == '_' || c == '-' {
            upper = true;
        } else if upper {
            out.extend(c.to_uppercase());
            upper = false;
        } else {
            out.push(c);
        }
    }
    if out.chars().next().is_none_or(|c| c.is_ascii_digit()) {
        out.insert(0, 'M');
    }
    out
}

/// `double_integrator` → `double-integrator-controller`: the generated
/// crate's package name, lowercase so that its crate name is snake case.
pub fn package_name(system: &str) -> String {
    format!(
        "{}-controller",
        system.to_ascii_lowercase().replace('_', "-")
    )
}

/// The name code uses for the generated crate: `double_integrator_controller`.
pub fn crate_name(system: &str) -> String {
    package_name(system).replace('-', "_")
}

/// Names a generated module defines or uses unqualified, which the
/// system's type must not take: its own items, and the prelude names its
/// code refers to (`Self` is a keyword). `mpcbf-codegen` tests that every
/// item it emits is listed here.
pub const TAKEN_TYPE_NAMES: &[&str] = &[
    "Self", "Storage", "DIMS", "Q", "R", "S", "GOAL", "Some", "None", "Ok", "Err", "Result",
    "Option", "Default", "Kernels", "WRITTEN",
];

/// Why a system name cannot name a generated crate, if it cannot.
pub fn system_name_problem(system: &str) -> Option<String> {
    if !system.starts_with(|c: char| c.is_ascii_alphabetic()) {
        return Some(format!(
            "the package name `{}` would not start with a letter",
            package_name(system)
        ));
    }
    let ty = type_name(system);
    TAKEN_TYPE_NAMES
        .contains(&ty.as_str())
        .then(|| format!("its type would be `{ty}`, which the generated code already uses"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_become_types_and_packages() {
        assert_eq!(type_name("linear2d"), "Linear2d");
        assert_eq!(type_name("double_integrator"), "DoubleIntegrator");
        assert_eq!(type_name("x_"), "X");
        assert_eq!(
            package_name("double_integrator"),
            "double-integrator-controller"
        );
        assert_eq!(package_name("Quad_X"), "quad-x-controller");
        assert_eq!(crate_name("Quad_X"), "quad_x_controller");
    }

    #[test]
    fn names_that_break_the_crate_are_named() {
        for bad in [
            "_", "__", "_1", "_a", "self", "self_", "storage", "q", "s", "GOAL", "DIMS", "some",
        ] {
            assert!(system_name_problem(bad).is_some(), "{bad}");
        }
        for good in ["plant", "type", "fn_", "quad", "goal", "linear2d", "a_1"] {
            assert_eq!(system_name_problem(good), None, "{good}");
        }
    }
}

//! Shared helpers for the cross-crate tests in `tests/tests/`.

use std::path::{Path, PathBuf};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf()
}

/// Every spec in `specs/`, sorted by name.
pub fn specs() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("specs"))
        .expect("specs/ exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "mpcbf"))
        .collect();
    v.sort();
    v
}

/// A path relative to the workspace root, with forward slashes, for
/// messages that must not depend on where the checkout lives.
pub fn relative(p: &Path) -> String {
    p.strip_prefix(root())
        .unwrap_or(p)
        .to_string_lossy()
        .replace('\\', "/")
}

/// Every spec's generated controller, compiled with warnings and missing
/// docs as errors, exactly as a downstream crate would include it.
#[deny(warnings, missing_docs)]
pub mod generated {
    /// `specs/double_integrator.mpcbf`.
    pub mod double_integrator {
        mpcbf_runtime::include_controller!("double_integrator");
    }
    /// `specs/double_integrator_robust.mpcbf`.
    pub mod double_integrator_robust {
        mpcbf_runtime::include_controller!("double_integrator_robust");
    }
    /// `specs/linear2d.mpcbf`.
    pub mod linear2d {
        mpcbf_runtime::include_controller!("linear2d");
    }
    /// `specs/linear2d_robust.mpcbf`.
    pub mod linear2d_robust {
        mpcbf_runtime::include_controller!("linear2d_robust");
    }
    /// `specs/rigid_body.mpcbf` (polynomial dynamics).
    pub mod rigid_body {
        mpcbf_runtime::include_controller!("rigid_body");
    }
    /// `specs/quadrotor.mpcbf`.
    pub mod quadrotor {
        mpcbf_runtime::include_controller!("quadrotor");
    }
    /// `specs/superellipse.mpcbf`.
    pub mod superellipse {
        mpcbf_runtime::include_controller!("superellipse");
    }
    /// `specs/van_der_pol.mpcbf` (polynomial dynamics and laws).
    pub mod van_der_pol {
        mpcbf_runtime::include_controller!("van_der_pol");
    }
}

//! Every failure as a typed Python exception. The classes are defined in
//! Python (`mpcbf/errors.py`, so they carry docstrings and attributes a
//! notebook user can read); this module builds them from the compiler's
//! typed errors, never from a message's text.

use mpcbf_codegen::{CertifyError, LoadError};
use mpcbf_dsl::{Diagnostics, diag};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// Stable codes of the failures that are not diagnostics of a spec
/// (those carry their own `E…` codes); docs/python.md lists them.
pub mod code {
    /// A file could not be read or written.
    pub const IO: &str = "io";
    /// The certificate file is not a certificate.
    pub const CERTIFICATE_READ: &str = "certificate-read";
    /// The certificate matches the spec but fails verification.
    pub const CERTIFICATE_TAMPERED: &str = "certificate-tampered";
    /// The certificate is for another version of the spec.
    pub const CERTIFICATE_STALE: &str = "certificate-stale";
    /// There is no certificate to certify from.
    pub const CERTIFICATE_MISSING: &str = "certificate-missing";
    /// An argument is out of its range or of the wrong length.
    pub const ARGUMENT: &str = "argument";
    /// A controller setting is out of range.
    pub const SETTINGS: &str = "settings";
    /// The plant asked for does not exist for this spec.
    pub const PLANT: &str = "plant";
    /// Generating a crate failed.
    pub const GENERATE: &str = "generate";
}

/// An exception of class `class` (from `mpcbf.errors`) with keyword
/// attributes.
fn raise(py: Python<'_>, class: &str, kwargs: &Bound<'_, PyDict>) -> PyErr {
    let made = py
        .import("mpcbf.errors")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.call((), Some(kwargs)));
    match made {
        Ok(e) => PyErr::from_value(e),
        Err(e) => e,
    }
}

/// A failure with a code and a message, of class `class`.
pub fn error(py: Python<'_>, class: &str, code: &str, message: &str) -> PyErr {
    let kwargs = PyDict::new(py);
    let set = || -> PyResult<()> {
        kwargs.set_item("code", code)?;
        kwargs.set_item("message", message)?;
        Ok(())
    };
    match set() {
        Ok(()) => raise(py, class, &kwargs),
        Err(e) => e,
    }
}

/// An argument error (`ValueError` too).
pub fn argument(py: Python<'_>, message: impl AsRef<str>) -> PyErr {
    error(py, "ArgumentError", code::ARGUMENT, message.as_ref())
}

/// The diagnostics of a spec as a `SpecError` (or, for synthesis
/// failures, `class`): the first error's code, message, line, column and
/// hint, every error in `errors`, and the CLI's rendering.
pub fn diagnostics(py: Python<'_>, class: &str, d: &Diagnostics) -> PyErr {
    with_context(py, class, d, "")
}

/// [`diagnostics`] whose rendering starts with `context`, as the CLI's
/// stderr does (the model's lines a precheck error depends on).
fn with_context(py: Python<'_>, class: &str, d: &Diagnostics, context: &str) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let errors = PyList::empty(py);
        for e in &d.errors {
            let (line, column) = diag::line_col(&d.source, e.span().start);
            let item = PyDict::new(py);
            item.set_item("code", e.code.as_str())?;
            item.set_item("message", &e.message)?;
            item.set_item("line", line)?;
            item.set_item("column", column)?;
            item.set_item("hint", e.hint.as_deref())?;
            errors.append(item)?;
        }
        let kwargs = PyDict::new(py);
        kwargs.set_item("errors", errors)?;
        kwargs.set_item("file", &d.file)?;
        kwargs.set_item("rendered", format!("{context}{}", d.render_plain()))?;
        Ok(raise(py, class, &kwargs))
    };
    build().unwrap_or_else(|e| e)
}

/// A load failure: `SpecError`, or `MpcbfIOError` for a file that cannot
/// be read.
pub fn load(py: Python<'_>, e: &LoadError) -> PyErr {
    match e {
        LoadError::Spec(d) => diagnostics(py, "SpecError", d),
        LoadError::Precheck(problem, d) => with_context(
            py,
            "SpecError",
            d,
            &mpcbf_sim::report::precheck_context(problem, &d.file),
        ),
        io @ LoadError::Io(..) => error(py, "MpcbfIOError", code::IO, &io.to_string()),
    }
}

/// A certification failure: `SynthesisError` with the located diagnostics
/// (codes `E1001`–`E1007`), or `CertificateError`.
pub fn certify(py: Python<'_>, e: &CertifyError) -> PyErr {
    if let Some(d) = e.diagnostics() {
        return diagnostics(py, "SynthesisError", d);
    }
    let code = match e {
        CertifyError::Read(_) => code::CERTIFICATE_READ,
        CertifyError::Tampered { .. } => code::CERTIFICATE_TAMPERED,
        CertifyError::NeedsSynthesis {
            found: mpcbf_codegen::Found::Missing,
            ..
        } => code::CERTIFICATE_MISSING,
        CertifyError::NeedsSynthesis { .. } => code::CERTIFICATE_STALE,
        // A synthesis failure of a problem without a source map.
        CertifyError::Synth { .. } => "synthesis",
    };
    let class = if matches!(e, CertifyError::Synth { .. }) {
        "SynthesisError"
    } else {
        "CertificateError"
    };
    error(py, class, code, &e.to_string())
}

/// A failure of the extension itself (a worker thread that panicked).
pub fn internal(message: impl Into<String>) -> PyErr {
    PyRuntimeError::new_err(message.into())
}

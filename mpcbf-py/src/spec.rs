//! `_Spec`: a validated spec, and the two ways to a verified certificate.

use std::path::PathBuf;
use std::sync::Arc;

use mpcbf_codegen::Problem;
use pyo3::prelude::*;

use crate::compiled::PyCompiled;
use crate::errors::{self, code};
use crate::work;

/// A validated spec (`mpcbf.Spec` wraps it).
#[pyclass(name = "_Spec", module = "mpcbf._mpcbf", frozen)]
pub struct PySpec {
    problem: Arc<Problem>,
    /// The file it was read from; `None` for [`loads`].
    path: Option<PathBuf>,
}

/// Reads and validates a spec file, with the checks `mpcbf-gen check` runs.
#[pyfunction]
pub fn load(py: Python<'_>, path: PathBuf) -> PyResult<PySpec> {
    let problem = mpcbf_codegen::load(&path).map_err(|e| errors::load(py, &e))?;
    Ok(PySpec {
        problem: Arc::new(problem),
        path: Some(path),
    })
}

/// Validates a spec held in a string; `name` stands for the file in
/// diagnostics.
#[pyfunction]
pub fn loads(py: Python<'_>, text: &str, name: &str) -> PyResult<PySpec> {
    let problem =
        mpcbf_codegen::load_bytes(text.as_bytes(), name).map_err(|e| errors::load(py, &e))?;
    Ok(PySpec {
        problem: Arc::new(problem),
        path: None,
    })
}

#[pymethods]
impl PySpec {
    /// The system's name.
    #[getter]
    fn name(&self) -> String {
        self.problem.name.clone()
    }

    /// The file it was read from, if any.
    #[getter]
    fn path(&self) -> Option<PathBuf> {
        self.path.clone()
    }

    /// Where its certificate lives (beside the file), if it has a file.
    #[getter]
    fn certificate_path(&self) -> Option<PathBuf> {
        self.path.as_deref().map(mpcbf_codegen::certificate_path)
    }

    /// `mpcbf-gen check`'s summary.
    #[getter]
    fn summary(&self) -> String {
        let label = self
            .path
            .as_ref()
            .map_or_else(|| "<string>".to_string(), |p| p.display().to_string());
        mpcbf_sim::report::problem_summary(&self.problem, &label)
    }

    /// The validated problem as JSON (docs/json-model.md).
    fn model_json(&self) -> PyResult<String> {
        serde_json::to_string(&*self.problem)
            .map_err(|e| errors::internal(format!("cannot serialize the model: {e}")))
    }

    /// The state, input and fixed-point names.
    fn names(&self) -> (Vec<String>, Vec<String>, Vec<String>) {
        let p = &self.problem;
        (
            p.states.clone(),
            p.inputs.clone(),
            p.fixed_points.iter().map(|f| f.name.clone()).collect(),
        )
    }

    /// Synthesizes and verifies the sets (reusing a certificate beside the
    /// file whose spec hash matches, unless `fresh`), then lowers and
    /// routes: `mpcbf-gen synth`'s work. `progress(done, total)` is called
    /// as fixed points finish. `search_seconds` caps each E1004 search for
    /// the largest disturbance that passes (`synth --search-seconds`).
    #[pyo3(signature = (fresh, feedback_degree, progress=None, search_seconds=30.0))]
    fn synthesize(
        &self,
        py: Python<'_>,
        fresh: bool,
        feedback_degree: u32,
        progress: Option<&Bound<'_, PyAny>>,
        search_seconds: f64,
    ) -> PyResult<PyCompiled> {
        let Ok(search_limit) = std::time::Duration::try_from_secs_f64(search_seconds) else {
            return Err(errors::argument(
                py,
                format!("search_seconds must be a number of seconds ≥ 0, got {search_seconds}"),
            ));
        };
        let problem = (*self.problem).clone();
        let cert_path = self.certificate_path().filter(|_| !fresh);
        let out = work::run(py, progress, move |state| {
            let opts = mpcbf_codegen::SynthOptions {
                feedback_degree,
                search_limit,
                progress: Some(mpcbf_codegen::ProgressHook(Arc::new(move |d, t| {
                    state.update(d, t)
                }))),
                ..mpcbf_codegen::SynthOptions::default()
            };
            mpcbf_codegen::compile(problem, cert_path.as_deref(), &opts)
        })?;
        out.map(PyCompiled::new)
            .map_err(|e| errors::certify(py, &e))
    }

    /// The committed certificate beside the file, verified; never
    /// synthesizes.
    fn certify(&self, py: Python<'_>) -> PyResult<PyCompiled> {
        let Some(path) = self.path.clone() else {
            return Err(errors::error(
                py,
                "CertificateError",
                code::CERTIFICATE_MISSING,
                "a spec loaded from a string has no certificate beside it; use synthesize()",
            ));
        };
        let cert = mpcbf_codegen::certificate_path(&path);
        if !cert.exists() {
            return Err(errors::error(
                py,
                "CertificateError",
                code::CERTIFICATE_MISSING,
                &format!(
                    "there is no certificate `{}`; synthesize() makes one and write_certificate() stores it",
                    cert.display()
                ),
            ));
        }
        let problem = (*self.problem).clone();
        let out = work::run(py, None, move |_| {
            use mpcbf_codegen::{Compiled, Provenance};
            let verified = mpcbf_codegen::reuse(&problem, &cert)?;
            let format = verified.get().format_version;
            Ok(Compiled::new(
                problem,
                verified,
                Provenance::Reused { format },
                Vec::new(),
            ))
        })?;
        out.map(PyCompiled::new)
            .map_err(|e| errors::certify(py, &e))
    }
}

//! `mpcbf._mpcbf`: the extension module under the `mpcbf` Python package
//! (docs/python.md). It is a thin front door, like the CLI: every result
//! comes from `mpcbf-codegen` (load, certify, lower, route, emit),
//! `mpcbf-sim` (runs, reports, figures) and `mpcbf-runtime` (the
//! controller), and reports cross as the CLI's documented JSON. The Python
//! package (`python/mpcbf/`) adds the classes users see, numpy arrays,
//! exceptions and plots.
//!
//! - [`spec`]: `load`, `loads` and `_Spec` (summary, model, synthesize,
//!   certify);
//! - [`compiled`]: `_Compiled` (sets, tube, sampling gap, runs, compare,
//!   roa, montecarlo, generate) and `_Run`;
//! - [`controller`]: `_Controller`, the runtime's controller;
//! - [`options`]: simulation options from a dict, checked as the CLI does;
//! - [`work`]: long jobs off the GIL, with progress and Ctrl-C;
//! - [`errors`]: typed Python exceptions from the compiler's errors.

use pyo3::prelude::*;

mod compiled;
mod controller;
mod errors;
mod options;
mod spec;
mod work;

/// The extension module.
#[pymodule]
fn _mpcbf(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(spec::load, m)?)?;
    m.add_function(wrap_pyfunction!(spec::loads, m)?)?;
    m.add_class::<spec::PySpec>()?;
    m.add_class::<compiled::PyCompiled>()?;
    m.add_class::<compiled::PyRun>()?;
    m.add_class::<controller::PyController>()?;
    Ok(())
}

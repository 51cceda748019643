//! `_Controller`: the runtime's `Controller` over a spec's interpreted
//! model, owned by a Python object.
//!
//! The runtime's controller borrows its workspace (firmware gives it a
//! static array). Here the workspace is a heap block that this object owns
//! and frees after the controller that borrows it is gone; see
//! [`Owned`]. Each Python object has its own controller and workspace, so
//! two threads with one controller each share nothing.

use std::mem::ManuallyDrop;

use mpcbf_codegen::Compiled;
use mpcbf_codegen::Interpreted;
use mpcbf_runtime::ffi::CSettings;
use mpcbf_runtime::{Controller, Model, Settings, Status, Switches, workspace_len};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{self, code};

/// A controller and the workspace it borrows, freed in that order.
struct Owned {
    /// Borrows `*buf` for as long as `self` lives (the `'static` is a
    /// promise this type keeps, not a fact: see `Drop`).
    controller: ManuallyDrop<Controller<'static, Interpreted>>,
    /// The workspace, from `Box::into_raw`; only the controller touches it.
    buf: *mut [f64],
}

// SAFETY: `buf` is owned by this value alone (no other pointer to it
// exists once `new` returns) and is reached only through `controller`,
// which is `Send`; moving both to another thread together is sound.
unsafe impl Send for Owned {}
// SAFETY: `&Owned` gives no access to the workspace except through
// `&Controller`, which is `Sync`; mutation needs `&mut Owned`.
unsafe impl Sync for Owned {}

impl Owned {
    fn new(
        model: Interpreted,
        (settings, switches): (Settings, Switches),
    ) -> Result<Owned, mpcbf_runtime::BuildError> {
        let len = workspace_len(model.dims());
        let buf: *mut [f64] = Box::into_raw(vec![0.0; len].into_boxed_slice());
        // SAFETY: `buf` comes from `Box::into_raw`, so it is valid, aligned
        // and unaliased; it stays allocated until `Drop`, which first drops
        // the controller that holds this borrow.
        let view: &'static mut [f64] = unsafe { &mut *buf };
        match Controller::new(model, view, settings) {
            Ok(mut c) => Ok(Owned {
                controller: {
                    c.set_switches(switches);
                    ManuallyDrop::new(c)
                },
                buf,
            }),
            Err(e) => {
                // SAFETY: the failed `new` dropped its borrow; `buf` is
                // freed once, here.
                drop(unsafe { Box::from_raw(buf) });
                Err(e)
            }
        }
    }
}

impl Drop for Owned {
    fn drop(&mut self) {
        // SAFETY: the controller is dropped exactly once, here, and
        // before the workspace it borrows; `buf` is freed exactly once.
        unsafe {
            ManuallyDrop::drop(&mut self.controller);
            drop(Box::from_raw(self.buf));
        }
    }
}

/// An MPCBF controller (`mpcbf.Controller` wraps it).
#[pyclass(name = "_Controller", module = "mpcbf._mpcbf")]
pub struct PyController {
    owned: Owned,
    /// The last step's status, `None` before the first (and after reset).
    last: Option<Status>,
    nx: usize,
    nu: usize,
    /// The goals' fixed points, by handle (`mpc.goals`, or the one goal).
    goals: Vec<String>,
}

/// The C API's settings from keyword arguments: the same names, defaults
/// and ranges (`mpcbf_runtime::ffi::CSettings`), so a controller tuned in
/// Python is tuned the same in C; and the lab's switches
/// (`mpcbf_runtime::Switches`), which firmware does not have, by their
/// Rust names.
fn settings(py: Python<'_>, kw: &Bound<'_, PyDict>) -> PyResult<(Settings, Switches)> {
    let mut c = CSettings::from_settings(&Settings::default());
    let mut lab = Switches::FIRMWARE;
    for (k, v) in kw.iter() {
        let key: String = k.extract()?;
        let bad = |what: &str| errors::argument(py, format!("setting `{key}` takes {what}"));
        let count = || v.extract::<u32>().map_err(|_| bad("a count"));
        let real = || v.extract::<f64>().map_err(|_| bad("a number"));
        let flag = || v.extract::<bool>().map(u8::from).map_err(|_| bad("a bool"));
        match key.as_str() {
            "max_iter" => c.max_iter = count()?,
            "scp_iters" => c.scp_iters = count()?,
            "tol" => c.tol = real()?,
            "gap_tol" => c.gap_tol = real()?,
            "safe_margin" => c.safe_margin = real()?,
            "terminal_margin" => c.terminal_margin = real()?,
            "filter_regularization" => c.filter_regularization = real()?,
            "split_cold" => c.split_cold = flag()?,
            "scp_refine" => lab.scp_refine = flag()? != 0,
            "terminal_sets" => lab.terminal_sets = flag()? != 0,
            "robust" => lab.robust = flag()? != 0,
            "skip_unreachable" => lab.skip_unreachable = flag()? != 0,
            "route" => lab.route = flag()? != 0,
            "follow" => lab.follow = flag()? != 0,
            _ => {
                return Err(errors::argument(
                    py,
                    format!(
                        "unknown setting `{key}`; the settings are max_iter, scp_iters, tol, gap_tol, \
                         safe_margin, terminal_margin, filter_regularization, split_cold, scp_refine, \
                         terminal_sets, robust, skip_unreachable, route, follow"
                    ),
                ));
            }
        }
    }
    let settings = c.to_settings().ok_or_else(|| {
        errors::error(
            py,
            "SettingsError",
            code::SETTINGS,
            "a setting is out of range: max_iter 1 to 1000, scp_iters 1 to 100, tol and gap_tol in (0, 1), \
             margins and filter_regularization finite and ≥ 0",
        )
    })?;
    Ok((settings, lab))
}

/// A status as `(name, fields)`: the fields of the Rust `Status`.
fn status(py: Python<'_>, s: &Status) -> PyResult<(String, Py<PyDict>)> {
    let d = PyDict::new(py);
    match *s {
        Status::Optimal {
            set,
            iterations,
            robust,
        } => {
            d.set_item("set", set)?;
            d.set_item("iterations", iterations)?;
            d.set_item("robust", robust)?;
        }
        Status::Fallback {
            steps_since_solve,
            set,
            robust,
        } => {
            d.set_item("set", set)?;
            d.set_item("steps_since_solve", steps_since_solve)?;
            d.set_item("robust", robust)?;
        }
        Status::BackupLaw { set, robust } => {
            d.set_item("set", set)?;
            d.set_item("robust", robust)?;
        }
        Status::NotCertified { terminal_violation } => {
            d.set_item("terminal_violation", terminal_violation)?;
        }
        Status::HorizonOnly { iterations } => d.set_item("iterations", iterations)?,
        Status::Follower {
            set,
            action,
            robust,
        } => {
            d.set_item("set", set)?;
            d.set_item("action", format!("{action:?}").to_lowercase())?;
            d.set_item("robust", robust)?;
        }
        Status::InvalidState => {}
    }
    Ok((
        mpcbf_sim::trajectory::status_name(s).to_string(),
        d.unbind(),
    ))
}

impl PyController {
    /// A controller of `c` with the given settings.
    pub fn new(py: Python<'_>, c: &Compiled, kw: &Bound<'_, PyDict>) -> PyResult<PyController> {
        let model = c.model();
        let d = model.dims();
        let owned = Owned::new(model, settings(py, kw)?)
            .map_err(|e| errors::internal(format!("cannot build the controller: {e:?}")))?;
        let mpc = &c.problem.mpc;
        let goals = match (&mpc.goals, &mpc.goal_fixed_point) {
            (g, _) if !g.is_empty() => g.clone(),
            (_, Some(g)) => vec![g.clone()],
            _ => Vec::new(),
        };
        Ok(PyController {
            owned,
            last: None,
            nx: d.nx,
            nu: d.nu,
            goals,
        })
    }

    fn state(&self, py: Python<'_>, x: &[f64], what: &str) -> PyResult<()> {
        if x.len() != self.nx {
            return Err(errors::argument(
                py,
                format!("`{what}` takes {} values, got {}", self.nx, x.len()),
            ));
        }
        Ok(())
    }
}

#[pymethods]
impl PyController {
    /// One control step (eq. 9): the input to apply and the status. A
    /// state with NaN or infinity is not an error: the status says
    /// `invalid_state` and the input is a bounded fallback (the plan's next), as on
    /// firmware.
    fn step(&mut self, py: Python<'_>, x: Vec<f64>) -> PyResult<(Vec<f64>, String, Py<PyDict>)> {
        self.state(py, &x, "x")?;
        let mut u = vec![0.0; self.nu];
        let s = self.owned.controller.step(&x, &mut u);
        self.last = Some(s);
        let (name, fields) = status(py, &s)?;
        Ok((u, name, fields))
    }

    /// One safety-filter step (eq. 10) of the reference input `u_ref`.
    fn filter(
        &mut self,
        py: Python<'_>,
        x: Vec<f64>,
        u_ref: Vec<f64>,
    ) -> PyResult<(Vec<f64>, String, Py<PyDict>)> {
        self.state(py, &x, "x")?;
        if u_ref.len() != self.nu {
            return Err(errors::argument(
                py,
                format!("`u_ref` takes {} values, got {}", self.nu, u_ref.len()),
            ));
        }
        let mut u = vec![0.0; self.nu];
        let s = self.owned.controller.filter(&x, &u_ref, &mut u);
        self.last = Some(s);
        let (name, fields) = status(py, &s)?;
        Ok((u, name, fields))
    }

    /// The last verified plan: `(states, inputs, set)`, states N + 1 rows
    /// of nx, inputs N rows of nu; `None` when there is none.
    #[allow(clippy::type_complexity)]
    fn plan(&self) -> Option<(Vec<Vec<f64>>, Vec<Vec<f64>>, Option<usize>)> {
        let c = &self.owned.controller;
        let n_sets = c.model().dims().n_sets;
        c.plan().map(|p| {
            (
                p.states.chunks(self.nx).map(<[f64]>::to_vec).collect(),
                p.inputs.chunks(self.nu).map(<[f64]>::to_vec).collect(),
                (p.set < n_sets).then_some(p.set),
            )
        })
    }

    /// The goals the controller may be sent to, by handle.
    fn goals(&self) -> Vec<String> {
        self.goals.clone()
    }

    /// The goal the controller is sent to, by name (`None` for a goal that
    /// is a state, not a fixed point).
    fn goal(&self) -> Option<String> {
        self.goals.get(self.owned.controller.goal().0).cloned()
    }

    /// Sends the controller to the goal `name` (one of `goals()`).
    fn set_goal(&mut self, py: Python<'_>, name: &str) -> PyResult<()> {
        let Some(g) = self.goals.iter().position(|n| n == name) else {
            return Err(errors::argument(
                py,
                format!(
                    "`{name}` is not one of the spec's goals ({}); `goals = [...]` in the `mpc` section lists them",
                    self.goals.join(", ")
                ),
            ));
        };
        self.owned
            .controller
            .set_goal(mpcbf_runtime::Goal(g))
            .map_err(|e| errors::internal(format!("the model refused goal {g}: {e:?}")))
    }

    /// Makes the stage costs track a reference: `x_ref` (N + 1)·nx and
    /// `u_ref` N·nu values, flattened stage by stage.
    fn set_reference(&mut self, py: Python<'_>, x_ref: Vec<f64>, u_ref: Vec<f64>) -> PyResult<()> {
        let d = self.owned.controller.model().dims();
        self.owned
            .controller
            .set_reference(&x_ref, &u_ref)
            .map_err(|e| match e {
                mpcbf_runtime::ReferenceError::WrongLength => errors::argument(
                    py,
                    format!(
                        "a reference has {} states of {} and {} inputs of {}, got {} and {} values",
                        d.horizon + 1,
                        d.nx,
                        d.horizon,
                        d.nu,
                        x_ref.len(),
                        u_ref.len()
                    ),
                ),
                mpcbf_runtime::ReferenceError::NotFinite => {
                    errors::argument(py, "a reference holds NaN or infinity")
                }
            })
    }

    /// Goes back to tracking the goal.
    fn clear_reference(&mut self) {
        self.owned.controller.clear_reference();
    }

    /// Forgets the plan and the warm starts.
    fn reset(&mut self) {
        self.owned.controller.reset();
        self.last = None;
    }

    /// What the last step did: its status and fields, the work (subproblems
    /// and interior-point iterations), the island tracked on the route and
    /// the route follower's bound on the steps left to the goal.
    fn info(&self, py: Python<'_>) -> PyResult<Py<PyDict>> {
        let c = &self.owned.controller;
        let d = PyDict::new(py);
        match &self.last {
            Some(s) => {
                let (name, fields) = status(py, s)?;
                d.set_item("status", name)?;
                d.set_item("fields", fields)?;
            }
            None => {
                d.set_item("status", py.None())?;
                d.set_item("fields", PyDict::new(py))?;
            }
        }
        let w = c.last_work();
        d.set_item("subproblems", w.subproblems)?;
        d.set_item("iterations", w.iterations)?;
        d.set_item("waypoint", c.waypoint())?;
        d.set_item("arrival", c.arrival())?;
        Ok(d.unbind())
    }
}

//! `_Compiled`: a spec with its verified certificate, lowered and routed
//! (`mpcbf_codegen::Compiled`), and everything the lab does with it. Reports
//! cross into Python as the CLI's JSON, so both front doors print the same
//! documented fields (docs/simulate.md); `mpcbf.Compiled` turns them into
//! dicts and numpy arrays.

use std::path::PathBuf;
use std::sync::Arc;

use mpcbf_codegen::Compiled;
use mpcbf_codegen::Runtime;
use mpcbf_sim::{Kind, RunReport, Trace};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde_json::{Value, json};

use crate::controller::PyController;
use crate::errors::{self, code};
use crate::{options, work};

/// A compiled spec (`mpcbf.Compiled` wraps it).
#[pyclass(name = "_Compiled", module = "mpcbf._mpcbf", frozen)]
pub struct PyCompiled {
    pub(crate) c: Arc<Compiled>,
}

/// One closed loop: its summary and its trace, kept for the figures.
#[pyclass(name = "_Run", module = "mpcbf._mpcbf", frozen)]
pub struct PyRun {
    c: Arc<Compiled>,
    report: RunReport,
    trace: Trace,
}

impl PyCompiled {
    /// Wraps a compiled spec.
    pub fn new(c: Compiled) -> Self {
        PyCompiled { c: Arc::new(c) }
    }
}

fn to_json<T: serde::Serialize>(v: &T) -> PyResult<String> {
    serde_json::to_string(v).map_err(|e| errors::internal(format!("cannot serialize: {e}")))
}

/// A matrix as rows.
fn rows(m: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

#[pymethods]
impl PyCompiled {
    /// The system's name.
    #[getter]
    fn name(&self) -> String {
        self.c.problem.name.clone()
    }

    /// The state and input names.
    fn names(&self) -> (Vec<String>, Vec<String>) {
        (self.c.problem.states.clone(), self.c.problem.inputs.clone())
    }

    /// `reused` (a committed certificate, verified) or `synthesized`.
    #[getter]
    fn provenance(&self) -> &'static str {
        match self.c.provenance {
            mpcbf_codegen::Provenance::Reused { .. } => "reused",
            mpcbf_codegen::Provenance::Synthesized { .. } => "synthesized",
        }
    }

    /// `mpcbf-gen synth`'s summary.
    #[getter]
    fn summary(&self) -> String {
        mpcbf_sim::report::certificate_summary(&self.c)
    }

    /// The certificate as written to `.cert.json` (docs/certificate.md).
    fn certificate_json(&self) -> PyResult<String> {
        mpcbf_codegen::certificate_json(&self.c.certificate)
            .map_err(|e| errors::internal(format!("cannot serialize the certificate: {e}")))
    }

    /// Writes the certificate to `path`; returns whether the file changed.
    fn write_certificate(&self, py: Python<'_>, path: PathBuf) -> PyResult<bool> {
        mpcbf_codegen::write_certificate(&path, &self.c.certificate).map_err(|e| {
            errors::error(
                py,
                "MpcbfIOError",
                code::IO,
                &format!("cannot write {}: {e}", path.display()),
            )
        })
    }

    /// The sets as JSON: per set its fixed point, center `x̄`, input `ū`,
    /// `P` (the set is `(x − x̄)ᵀP(x − x̄) ≤ 1`), gain `K`, the verified
    /// facts (volume, semi-axes, margins), the verified contraction
    /// `V(δ⁺) ≤ λV(δ) + μ`, and the route follower's arrival bound.
    fn sets_json(&self) -> PyResult<String> {
        let c = &self.c;
        let sets: Vec<Value> = c
            .certificate
            .get()
            .sets
            .iter()
            .enumerate()
            .map(|(j, s)| {
                let facts = c.lowered.sets.get(j).map(|t| &t.facts);
                let arrival = c.graph.arrival.get(j);
                json!({
                    "name": s.fixed_point,
                    "center": s.center,
                    "input": s.input,
                    "P": rows(&s.x_inv),
                    "K": rows(&s.k),
                    "level": s.level.unwrap_or(1.0),
                    "volume": facts.map(|f| f.volume),
                    "semi_axes": facts.map(|f| f.semi_axes.clone()),
                    "margins": facts.map(|f| f.margins.clone()),
                    "contraction": facts
                        .and_then(|f| f.contraction)
                        .map(|r| json!({"lambda": r.lambda, "mu": r.mu})),
                    "arrival_bound": arrival.and_then(|a| a.reach),
                    "next": arrival.and_then(|a| a.next),
                    "goal": j == c.graph.goal,
                })
            })
            .collect();
        to_json(&sets)
    }

    /// The island graph as JSON (edges, routes, arrival data).
    fn graph_json(&self) -> PyResult<String> {
        to_json(&self.c.graph)
    }

    /// The tube of a spec with a disturbance (or `plant = continuous`) as
    /// JSON, `None` without one: the disturbance box `m`, the tube gain
    /// `K_t`, the error boxes `ē_k` and the stage tightenings.
    fn tube_json(&self) -> PyResult<Option<String>> {
        // The tube verification checked the certificate against.
        let Some(t) = self.c.certificate.tube() else {
            return Ok(None);
        };
        to_json(&json!({
            "half_width": t.half_width,
            "gain": rows(&t.gain),
            "error_boxes": t.state,
            "safe": t.safe,
            "inputs": t.inputs,
            "rows": t.rows,
        }))
        .map(Some)
    }

    /// The proven sampling gap of a continuous-time spec as JSON (`None`
    /// for discrete time): the state box it holds on, `dt`, the per-state
    /// bounds on the model's one-sample error (`step`), on how far the
    /// state moves within a sample (`between`), and the part that joins
    /// the disturbance box (`model_gap`).
    fn sampling_gap_json(&self) -> PyResult<Option<String>> {
        let p = &self.c.problem;
        if !matches!(p.sampling(), mpcbf_dsl::Sampling::Continuous { .. }) {
            return Ok(None);
        }
        match mpcbf_codegen::sampling_gap(p, mpcbf_codegen::default_cuts(p.n())) {
            Ok(g) => to_json(&json!({
                "states": g.states,
                "dt": g.dt,
                "step": g.step,
                "between": g.between,
                "model_gap": g.model_gap(),
                "covered": p.discretization.plant == mpcbf_dsl::problem::Plant::Continuous,
            }))
            .map(Some),
            Err(e) => {
                use mpcbf_codegen::NoGap;
                let why = match e {
                    NoGap::Unbounded => "the safe set gives no box around it",
                    NoGap::NoEnclosure => "no enclosure of one sample's flow was found",
                    NoGap::DiscreteTime => return Ok(None),
                };
                to_json(&json!({ "error": format!("no bound on the gap to the continuous plant: {why}") }))
                    .map(Some)
            }
        }
    }

    /// A controller over the interpreted model of this spec: the runtime's
    /// `Controller`, the code a generated crate runs. `settings` are the C
    /// API's fields (`max_iter`, `tol`, …), range-checked the same way.
    fn controller(&self, py: Python<'_>, settings: &Bound<'_, PyDict>) -> PyResult<PyController> {
        PyController::new(py, &self.c, settings)
    }

    /// One closed loop (`mpcbf-gen simulate`): see `options::start` and
    /// `options::options` for the keys.
    fn simulate(&self, py: Python<'_>, opts: &Bound<'_, PyDict>) -> PyResult<PyRun> {
        let (kind, start) = options::start(&self.c.problem, opts)?;
        let rest = opts.copy()?;
        for k in ["controller", "x0", "scenario", "steps", "mode", "u_ref"] {
            if rest.contains(k)? {
                rest.del_item(k)?;
            }
        }
        let o = options::options(&self.c.problem, &rest)?;
        let c = Arc::clone(&self.c);
        let (report, trace) = work::run(py, None, move |_| mpcbf_sim::run(&c, kind, &start, &o))?;
        Ok(PyRun {
            c: Arc::clone(&self.c),
            report,
            trace,
        })
    }

    /// Every controller on every scenario (`mpcbf-gen compare`): the
    /// comparison's JSON and each run.
    #[pyo3(signature = (opts, steps=None, progress=None))]
    fn compare(
        &self,
        py: Python<'_>,
        opts: &Bound<'_, PyDict>,
        steps: Option<usize>,
        progress: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<(String, Vec<PyRun>)> {
        let o = options::options(&self.c.problem, opts)?;
        let c = Arc::clone(&self.c);
        let (cmp, traces) = work::run(py, progress, move |state| {
            let mut starts = mpcbf_sim::scenarios(&c.problem);
            if let Some(k) = steps {
                starts.iter_mut().for_each(|s| s.steps = k);
            }
            let kinds = Kind::for_problem(&c.problem);
            mpcbf_sim::compare::compare(&c, &starts, &kinds, &o, &|d, t| state.update(d, t))
        })?;
        let runs = cmp
            .runs
            .iter()
            .cloned()
            .zip(traces)
            .map(|(report, trace)| PyRun {
                c: Arc::clone(&self.c),
                report,
                trace,
            })
            .collect();
        Ok((to_json(&cmp)?, runs))
    }

    /// The region-of-attraction map (`mpcbf-gen roa`) as its JSON.
    #[pyo3(signature = (grid, steps, opts, progress=None))]
    fn roa(
        &self,
        py: Python<'_>,
        grid: usize,
        steps: usize,
        opts: &Bound<'_, PyDict>,
        progress: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<String> {
        if !(2..=201).contains(&grid) {
            return Err(errors::argument(py, "`grid` must be 2 to 201"));
        }
        let o = options::options(&self.c.problem, opts)?;
        let c = Arc::clone(&self.c);
        let report = work::run(py, progress, move |state| {
            mpcbf_sim::roa::map(&c, grid, steps, &o, &|d, t| state.update(d, t))
        })?;
        to_json(&report)
    }

    /// MPCBF from random safe starts (`mpcbf-gen montecarlo`): its JSON,
    /// and the solve time of every step (µs), which the JSON summarizes.
    #[pyo3(signature = (runs, seed, steps, opts, progress=None))]
    fn montecarlo(
        &self,
        py: Python<'_>,
        runs: usize,
        seed: u64,
        steps: usize,
        opts: &Bound<'_, PyDict>,
        progress: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<(String, Vec<f64>)> {
        if runs == 0 {
            return Err(errors::argument(py, "`runs` must be at least 1"));
        }
        let o = options::options(&self.c.problem, opts)?;
        let c = Arc::clone(&self.c);
        let report = work::run(py, progress, move |state| {
            mpcbf_sim::montecarlo::run_many(&c, runs, seed, steps, &o, &|d, t| state.update(d, t))
        })?;
        Ok((to_json(&report)?, report.times))
    }

    /// The phase-plane figure of some runs of this spec, as SVG.
    fn phase_svg(&self, runs: Vec<PyRef<'_, PyRun>>, title: &str) -> String {
        let bounds = mpcbf_sim::region::bounds(&self.c.problem, &self.c.certificate);
        let series: Vec<mpcbf_sim::plot::Series<'_>> = runs
            .iter()
            .map(|r| mpcbf_sim::plot::Series {
                label: format!("{} ({})", r.report.controller, r.report.start),
                trace: &r.trace,
            })
            .collect();
        mpcbf_sim::plot::phase(&self.c, &bounds, &series, title)
    }

    /// Writes the standalone controller crate into `out_dir` (the CLI's
    /// main job); returns the directory. `runtime` is `vendored`,
    /// `path:P`, `version:V` or `git:URL`.
    #[pyo3(signature = (out_dir, c_api, runtime, force, spec_label))]
    fn generate(
        &self,
        py: Python<'_>,
        out_dir: PathBuf,
        c_api: bool,
        runtime: &str,
        force: bool,
        spec_label: &str,
    ) -> PyResult<PathBuf> {
        let json = mpcbf_codegen::certificate_json(&self.c.certificate)
            .map_err(|e| errors::internal(format!("cannot serialize the certificate: {e}")))?;
        let files = mpcbf_codegen::crate_files(
            &self.c.lowered,
            &self.c.graph,
            &json,
            spec_label,
            &Runtime::parse(runtime),
            &mpcbf_codegen::EmitOptions { c_api },
        );
        let foreign = mpcbf_codegen::foreign_files(&out_dir, &files);
        if !foreign.is_empty() && !force {
            let list: Vec<String> = foreign.iter().map(|f| f.display().to_string()).collect();
            return Err(errors::error(
                py,
                "GenerateError",
                code::GENERATE,
                &format!(
                    "{} holds files that mpcbf did not write, and would overwrite them: {}; \
                     choose another directory, or pass force=True",
                    out_dir.display(),
                    list.join(", ")
                ),
            ));
        }
        mpcbf_codegen::write_crate(&out_dir, &files).map_err(|e| {
            errors::error(
                py,
                "MpcbfIOError",
                code::IO,
                &format!("cannot write {}: {e}", out_dir.display()),
            )
        })?;
        Ok(out_dir)
    }
}

#[pymethods]
impl PyRun {
    /// The run as `mpcbf-gen simulate --json --trajectory` prints it: the
    /// summary's fields and a `trajectory` of per-step arrays.
    fn json(&self) -> PyResult<String> {
        to_json(&mpcbf_sim::trajectory::RunWithTrajectory {
            report: &self.report,
            trajectory: mpcbf_sim::Trajectory::of(&self.c, &self.trace),
        })
    }

    /// The run's phase-plane figure (SVG), as `simulate --out` draws it.
    fn phase_svg(&self) -> String {
        let bounds = mpcbf_sim::region::bounds(&self.c.problem, &self.c.certificate);
        let title = format!(
            "{}: {} from {}",
            self.c.problem.name, self.report.controller, self.report.start
        );
        let series = [mpcbf_sim::plot::Series {
            label: format!("{} ({})", self.report.controller, self.report.start),
            trace: &self.trace,
        }];
        mpcbf_sim::plot::phase(&self.c, &bounds, &series, &title)
    }

    /// The run's time series (inputs, margin, set functions) as SVG.
    fn timeseries_svg(&self) -> String {
        let title = format!(
            "{}: {} from {}",
            self.c.problem.name, self.report.controller, self.report.start
        );
        mpcbf_sim::plot::timeseries(&self.c, &self.trace, &title)
    }
}

//! The simulation options a Python call passes, as a dict, turned into the
//! lab's types with the CLI's names and checks (`mpcbf-gen simulate
//! --help`): `controller`, `mode`, `x0`, `scenario`, `steps`, `u_ref`,
//! `plant`, `substeps`, `disturbance`, `draw`, `seed`, `goal_tol`,
//! `long_horizon`, `route`, `follow`. A key the dict lacks takes the CLI's
//! default; an unknown key is an error, so a typo never goes unnoticed.

use mpcbf_dsl::Problem;
use mpcbf_dsl::problem::Mode;
use mpcbf_sim::{Draw, Kind, Options, Plant, Start};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors;

const KEYS: [&str; 15] = [
    "controller",
    "mode",
    "x0",
    "scenario",
    "steps",
    "u_ref",
    "plant",
    "substeps",
    "disturbance",
    "draw",
    "seed",
    "goal_tol",
    "long_horizon",
    "route",
    "follow",
];

/// A dict's value at `key`, extracted, or `None` when absent or `None`.
fn get<'py, T: pyo3::conversion::FromPyObjectOwned<'py>>(
    d: &Bound<'py, PyDict>,
    key: &str,
) -> PyResult<Option<T>> {
    match d.get_item(key)? {
        Some(v) if !v.is_none() => v.extract::<T>().map(Some).map_err(|e| {
            let e: PyErr = e.into();
            errors::argument(d.py(), format!("`{key}`: {e}"))
        }),
        _ => Ok(None),
    }
}

/// Refuses keys that are not options.
fn check_keys(d: &Bound<'_, PyDict>) -> PyResult<()> {
    for k in d.keys() {
        let k: String = k.extract()?;
        if !KEYS.contains(&k.as_str()) {
            return Err(errors::argument(
                d.py(),
                format!("unknown option `{k}`; the options are {}", KEYS.join(", ")),
            ));
        }
    }
    Ok(())
}

/// The controller kind and whether it is the filter (`controller="filter"`).
pub fn kind(py: Python<'_>, name: &str) -> PyResult<(Kind, bool)> {
    Ok(match name {
        "mpcbf" => (Kind::Mpcbf, false),
        "filter" => (Kind::Mpcbf, true),
        "classic" => (Kind::Classic, false),
        "classic-long" => (Kind::ClassicLong, false),
        "cbf" => (Kind::Cbf, false),
        "mpcbf-nominal" => (Kind::MpcbfNominal, false),
        other => {
            return Err(errors::argument(
                py,
                format!(
                    "unknown controller `{other}`; use mpcbf, filter, classic, classic-long, cbf or mpcbf-nominal"
                ),
            ));
        }
    })
}

/// The options shared by every simulation (`simulate`, `compare`, `roa`,
/// `montecarlo`), checked against the problem as the CLI checks them.
pub fn options(problem: &Problem, d: &Bound<'_, PyDict>) -> PyResult<Options> {
    check_keys(d)?;
    let py = d.py();
    let defaults = Options::default();
    let mut opts = Options {
        goal_tol: get(d, "goal_tol")?.unwrap_or(defaults.goal_tol),
        long_horizon: get(d, "long_horizon")?.unwrap_or(defaults.long_horizon),
        seed: get(d, "seed")?.unwrap_or(defaults.seed),
        route: get(d, "route")?.unwrap_or(defaults.route),
        follow: get(d, "follow")?.unwrap_or(defaults.follow),
        ..defaults
    };
    if !(opts.goal_tol > 0.0 && opts.goal_tol.is_finite()) {
        return Err(errors::argument(py, "`goal_tol` must be positive"));
    }
    if !(1..=1000).contains(&opts.long_horizon) {
        return Err(errors::argument(py, "`long_horizon` must be 1 to 1000"));
    }
    let substeps: usize = get(d, "substeps")?.unwrap_or(20);
    opts.plant = match get::<String>(d, "plant")?.as_deref().unwrap_or("model") {
        "model" => Plant::Model,
        "continuous" => Plant::Continuous { substeps },
        other => {
            return Err(errors::argument(
                py,
                format!("unknown plant `{other}`; use model or continuous"),
            ));
        }
    };
    mpcbf_sim::closed_loop::check_plant(problem, opts.plant)
        .map_err(|e| errors::error(py, "PlantError", errors::code::PLANT, &e.to_string()))?;
    opts.draw = match get::<String>(d, "draw")?.as_deref().unwrap_or("uniform") {
        "uniform" => Draw::Uniform,
        "vertex" => Draw::Vertex,
        "adversarial" => Draw::Adversarial,
        other => {
            return Err(errors::argument(
                py,
                format!("unknown draw `{other}`; use uniform, vertex or adversarial"),
            ));
        }
    };
    match d.get_item("disturbance")? {
        Some(v) if v.extract::<String>().is_ok_and(|s| s == "spec") => {
            if problem.disturbance.is_none() {
                return Err(errors::argument(
                    py,
                    "disturbance=\"spec\": the spec declares no disturbance; add a `disturbance { … }` section or give a bound",
                ));
            }
            opts.from_spec = true;
        }
        Some(v) if !v.is_none() => {
            let b: f64 = v.extract().map_err(|_| {
                errors::argument(py, "`disturbance` is a bound (a float ≥ 0) or \"spec\"")
            })?;
            if !(b >= 0.0 && b.is_finite()) {
                return Err(errors::argument(py, "`disturbance` must be finite and ≥ 0"));
            }
            opts.disturbance = b;
        }
        _ => {}
    }
    Ok(opts)
}

/// The controller and the start of one run (`simulate`): `x0`, or the
/// scenario named `scenario`, or else the spec's first scenario; `steps`,
/// `mode` and `u_ref` override the start's.
pub fn start(problem: &Problem, d: &Bound<'_, PyDict>) -> PyResult<(Kind, Start)> {
    let py = d.py();
    let (kind, filter) = kind(
        py,
        &get::<String>(d, "controller")?.unwrap_or("mpcbf".into()),
    )?;
    let x0: Option<Vec<f64>> = get(d, "x0")?;
    let scenario: Option<String> = get(d, "scenario")?;
    let mut start = match (x0, scenario) {
        (Some(_), Some(_)) => {
            return Err(errors::argument(py, "give `x0` or `scenario`, not both"));
        }
        (Some(x0), None) => {
            if x0.len() != problem.n() || x0.iter().any(|v| !v.is_finite()) {
                return Err(errors::argument(
                    py,
                    format!(
                        "`x0` takes {} finite values ({})",
                        problem.n(),
                        problem.states.join(", ")
                    ),
                ));
            }
            Start {
                label: "x0".into(),
                x0,
                mode: Mode::Controller,
                u_ref: None,
                steps: 200,
                steering: Default::default(),
            }
        }
        (None, name) => {
            let all = mpcbf_sim::scenarios(problem);
            let names: Vec<&str> = all.iter().map(|s| s.label.as_str()).collect();
            let found = match &name {
                Some(n) => all.iter().find(|s| &s.label == n),
                None => all.first(),
            };
            match found {
                Some(s) => s.clone(),
                None => {
                    return Err(errors::argument(
                        py,
                        match name {
                            Some(n) => {
                                format!("no scenario `{n}`; the spec's are: {}", names.join(", "))
                            }
                            None => "the spec has no scenarios; give `x0`".to_string(),
                        },
                    ));
                }
            }
        }
    };
    if let Some(k) = get::<usize>(d, "steps")? {
        if !(1..=1_000_000).contains(&k) {
            return Err(errors::argument(py, "`steps` must be 1 to 1000000"));
        }
        start.steps = k;
    }
    if filter {
        start.mode = Mode::Filter;
    }
    match get::<String>(d, "mode")?.as_deref() {
        None => {}
        Some("controller") => start.mode = Mode::Controller,
        Some("filter") => start.mode = Mode::Filter,
        Some(other) => {
            return Err(errors::argument(
                py,
                format!("unknown mode `{other}`; use controller or filter"),
            ));
        }
    }
    if let Some(u) = get::<Vec<f64>>(d, "u_ref")? {
        if u.len() != problem.m() || u.iter().any(|v| !v.is_finite()) {
            return Err(errors::argument(
                py,
                format!(
                    "`u_ref` takes {} finite values ({})",
                    problem.m(),
                    problem.inputs.join(", ")
                ),
            ));
        }
        start.u_ref = Some(u);
    }
    Ok((kind, start))
}

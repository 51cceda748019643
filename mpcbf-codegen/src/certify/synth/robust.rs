//! The robust program: a set for a spec with a `disturbance` section,
//! robustly invariant for every disturbance in the box, the tube tightening
//! every constraint (docs/robust.md).

use mpcbf_dsl::Problem;
use nalgebra::DVector;

use super::lmi::RobustLmi;
use super::{Cause, Options, SetReport};
use crate::certify::certificate::CertifiedSet;
use crate::certify::tube::{self, Tube};
use crate::certify::verify::{self};

use super::nominal::*;

/// Synthesis of a robust set (docs/robust.md): a grid over the contraction
/// `λ` and the inflation `s`, one baseline SDP each; the best verified
/// shape is then refined as in the nominal case.
pub(super) fn synthesize_robust(
    problem: &Problem,
    j: usize,
    opts: &Options,
    t: &Tube,
) -> Result<(CertifiedSet, SetReport), Cause> {
    let base = prepare(problem, j, opts)?;
    for g in [&t.disturbance, &t.terminal, &t.last_box] {
        if g.ncols() > MAX_SYNTH_GENERATORS {
            return Err(Cause::Unsupported(format!(
                "robust synthesis enumerates the vertices of the disturbance box, which needs it to enter at most {MAX_SYNTH_GENERATORS} states"
            )));
        }
    }
    let fp = &problem.fixed_points[j];
    let d = &problem.discrete;
    let r = &d.a * DVector::from_column_slice(&fp.state)
        + &d.b * DVector::from_column_slice(&fp.input)
        + DVector::from_column_slice(&d.c)
        - DVector::from_column_slice(&fp.state);
    let zero = DVector::zeros(problem.n());
    let w = tube::vertices(&r, &t.disturbance);
    let terminal = tube::vertices(&zero, &t.terminal);
    let last_box = tube::vertices(&zero, &t.last_box);
    let size = |v: &[DVector<f64>]| v.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let w_size = size(&tube::vertices(&zero, &t.disturbance));
    // The inflation guess: `s ≈ ‖B_N‖/‖W‖ · (1 − λ)` when the backup
    // condition binds. Without a disturbance (`plant = continuous` on an
    // exact hold: only the path between samples widens `B_N`) nothing
    // binds it, and `s` is guessed against the nominal set's smallest
    // semi-axis instead, the same for every `λ`.
    let (ratio, per_lambda) = if w_size > 0.0 {
        (size(&last_box) / w_size, true)
    } else {
        let x = solve(&base, opts, &baseline(&base.shapes))?.x;
        let axis = crate::certify::linalg::min_eig(&x)
            .max(f64::MIN_POSITIVE)
            .sqrt();
        (size(&last_box) / axis, false)
    };
    let last = t.horizon() - 1;
    // The largest verified log det so far, and the data that gave it.
    let mut best: Option<f64> = None;
    let mut last_error = None;
    let quick = Options {
        baseline_only: true,
        ..opts.clone()
    };
    let mut chosen = None;
    for &lambda in &ROBUST_CONTRACTIONS {
        for &factor in &ROBUST_INFLATIONS {
            let s = ratio * if per_lambda { 1.0 - lambda } else { 1.0 } * factor;
            let data = match robust_data(&base, t, last, lambda, s, &w, &terminal, &last_box) {
                Ok(data) => data,
                Err(e) => {
                    last_error = Some(e);
                    continue;
                }
            };
            match synthesize_one(problem, j, &quick, Some(&data), Some(t)) {
                Ok((set, _)) => {
                    let log_det = verify::shape_of(&set.x_inv).map_or(f64::NEG_INFINITY, |s| s.0);
                    if best.is_none_or(|b| log_det > b) {
                        best = Some(log_det);
                        chosen = Some(data);
                    }
                }
                Err(e) => last_error = Some(e),
            }
        }
    }
    let Some(data) = chosen else {
        return Err(last_error.unwrap_or(Cause::Infeasible));
    };
    let (set, mut report) = synthesize_one(problem, j, opts, Some(&data), Some(t))?;
    report.sdps += ROBUST_CONTRACTIONS.len() * ROBUST_INFLATIONS.len();
    Ok((set, report))
}

/// The data of one robust shape step: the inflated, tightened containment
/// constraints and the rooms of the inputs, which must also hold for the
/// local law at the last stage of a shifted plan.
#[allow(clippy::too_many_arguments)]
pub(super) fn robust_data(
    base: &Data,
    t: &Tube,
    last: usize,
    lambda: f64,
    s: f64,
    w: &[DVector<f64>],
    terminal: &[DVector<f64>],
    last_box: &[DVector<f64>],
) -> Result<Data, Cause> {
    // `tube::crowding` has refused every case below before this runs; a
    // failure here is the same cause, without the numbers.
    let no_room = || Cause::TubeTooWide {
        last_box: t.state[t.horizon()].clone(),
        crowded: Vec::new(),
        shares: Box::new(t.shares()),
    };
    let kappa = &t.safe[t.horizon()];
    let mut shapes = Vec::with_capacity(base.originals.len());
    for (i, shape) in base.originals.iter().enumerate() {
        let Shape::Quad(q) = shape else {
            return Err(Cause::Unsupported(
                "a disturbance needs safe-set polynomials of degree at most 2".into(),
            ));
        };
        let q2 = tube::inflated(q, s, 2.0 * kappa[i]);
        if !(q2.c > 0.0) {
            return Err(no_room());
        }
        shapes.push(Shape::Quad(q2));
    }
    let tighten = |room: f64, spent: f64| -> Result<f64, Cause> {
        if room == 0.0 {
            // An input on its bound gets no feedback; the tube must not
            // spend any of it either.
            return if spent == 0.0 {
                Ok(0.0)
            } else {
                Err(no_room())
            };
        }
        let left = room - spent;
        if left <= 0.0 {
            return Err(no_room());
        }
        Ok(room.min(lambda * left))
    };
    let room = base
        .room
        .iter()
        .zip(&t.inputs[last])
        .map(|(room, spent)| tighten(*room, *spent))
        .collect::<Result<Vec<_>, _>>()?;
    let rows = base
        .rows
        .iter()
        .zip(&t.rows[last])
        .map(|((a, room), spent)| Ok((a.clone(), tighten(*room, *spent)?)))
        .collect::<Result<Vec<_>, Cause>>()?;
    Ok(Data {
        shapes,
        room,
        rows,
        robust: Some(RobustLmi {
            lambda,
            disturbance: w.to_vec(),
            terminal: terminal.to_vec(),
            last_box: last_box.to_vec(),
            inflation: s,
        }),
        ..base.clone()
    })
}

/// Contractions `λ` the robust search tries: `‖A_cl‖_P ≤ λ` leaves
/// `1 − λ` of the set's radius for the disturbance.
pub(super) const ROBUST_CONTRACTIONS: [f64; 11] = [
    0.5, 0.7, 0.8, 0.9, 0.95, 0.97, 0.98, 0.99, 0.995, 0.998, 0.999,
];

/// Inflations the robust search tries, as multiples of the natural guess
/// `(1 − λ)·max‖e‖/max‖w‖` (the last error box's size over the
/// disturbance's, times the disturbance's share of the set's radius).
pub(super) const ROBUST_INFLATIONS: [f64; 3] = [0.5, 1.0, 2.0];

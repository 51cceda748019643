//! The polynomial program: a set and a (polynomial) law per fixed point of
//! polynomial dynamics, from the matrix SOS conditions of `polynomial_lmi`, with
//! every certificate rounded and proven by `crate::certify::rigor`.

use mpcbf_dsl::Problem;

use super::polynomial_certificates::POLY_CONTRACTION;
use super::{Cause, Options, SetReport};
use crate::certify::certificate::CertifiedSet;
use crate::certify::linalg::spd_inverse;
use crate::certify::tube::Tube;
use crate::certify::verify::{self};

use super::nominal::*;

/// The step, in seconds, that the robust search's rates per second assume
/// for a discrete-time spec without a sample time: a rate `r` then asks for
/// a contraction of `exp(−r/20)` per step, what it asks of a spec sampled
/// at 20 Hz.
const UNTIMED_STEP: f64 = 0.05;

/// Synthesis for polynomial dynamics (docs/certificate.md, "Polynomial
/// dynamics"): the linearization's set gives the shape of the region; a
/// search over its size `γ` solves the polynomial shape step on each
/// (stopping once the verified volume falls after a success), and the best
/// verified set is then refined with the exact S-lemma containment.
pub(super) fn synthesize_polynomial(
    problem: &Problem,
    j: usize,
    opts: &Options,
    tube: Option<&Tube>,
) -> Result<(CertifiedSet, SetReport), Cause> {
    let Some(t) = tube else {
        return synthesize_at(problem, j, opts, None, POLY_CONTRACTION);
    };
    if opts.feedback_degree > 0 {
        return Err(Cause::Unsupported(
            "a robust set of polynomial dynamics needs a linear local law (feedback degree 0)"
                .into(),
        ));
    }
    // A robust set needs room below level 1 for the disturbance, so the
    // law must contract faster than nominal invariance asks: the largest
    // verified set over a grid of contractions.
    let mut best: Option<(f64, (CertifiedSet, SetReport))> = None;
    let mut last_error = None;
    let mut sdps = 0;
    // The contractions per step from rates per second, so that a shorter
    // sample asks for the same decay in time.
    let dt = problem.sampling().seconds().unwrap_or(UNTIMED_STEP);
    for rate in ROBUST_POLY_RATES {
        let lambda = libm::exp(-rate * dt);
        // From gentle to strong: a stronger contraction only pays while the
        // set grows, so the search stops once it no longer does.
        match synthesize_at(problem, j, opts, Some(t), lambda) {
            Ok((set, report)) => {
                sdps += report.sdps;
                let log_det = verify::shape_of(&set.x_inv).map_or(f64::NEG_INFINITY, |s| s.0);
                if best.as_ref().is_some_and(|(b, _)| log_det <= *b) {
                    break;
                }
                best = Some((log_det, (set, report)));
            }
            Err(_) if best.is_some() => break,
            Err(e) => last_error = Some(e),
        }
    }
    match best {
        Some((_, (set, report))) => Ok((set, SetReport { sdps, ..report })),
        None => Err(last_error.unwrap_or(Cause::Infeasible)),
    }
}

/// The decay rates `c` (per second) the robust polynomial search tries, as
/// contractions `λ = e^{−c·dt}` of `V(δ⁺) ≤ λ V(δ)` on the region.
pub(super) const ROBUST_POLY_RATES: [f64; 6] = [0.5, 1.0, 2.0, 4.0, 8.0, 14.0];

/// The region search at one contraction `λ` of the shape step.
fn synthesize_at(
    problem: &Problem,
    j: usize,
    opts: &Options,
    tube: Option<&Tube>,
    lambda: f64,
) -> Result<(CertifiedSet, SetReport), Cause> {
    let mut base = prepare(problem, j, opts)?;
    if let Some(p) = base.poly.as_mut() {
        p.contraction = lambda;
    }
    let linear = Data {
        poly: None,
        ..base.clone()
    };
    let x_lin = solve(&linear, opts, &baseline(&linear.shapes))?.x;
    let quick = Options {
        baseline_only: true,
        ..opts.clone()
    };
    let mut sdps = 1;
    let mut attempt = |gamma: f64| -> Result<(f64, Data), Cause> {
        sdps += 1;
        let region = spd_inverse(&(&x_lin * gamma)).ok_or_else(|| Cause::Solver {
            status: "the linearization's set is degenerate".into(),
        })?;
        let mut data = base.clone();
        if let Some(p) = data.poly.as_mut() {
            p.region = exact_symmetric(&region);
        }
        let (set, _) = synthesize_one(problem, j, &quick, Some(&data), tube)?;
        let log_det = verify::shape_of(&set.x_inv).map_or(f64::NEG_INFINITY, |s| s.0);
        Ok((log_det, data))
    };
    // The grid, large to small, stopping once the volume falls after a
    // success; `above` is the smallest region that failed before it.
    let mut best: Option<(f64, f64, Data)> = None;
    let mut above: Option<f64> = None;
    let mut last_error = None;
    for gamma in POLY_REGIONS {
        match attempt(gamma) {
            Ok((log_det, data)) => match &best {
                Some((b, _, _)) if log_det <= *b => break,
                _ => best = Some((log_det, gamma, data)),
            },
            Err(e) => {
                if best.is_some() {
                    break;
                }
                above = Some(gamma);
                last_error = Some(e);
            }
        }
    }
    // Between the best region and the failed one above it, the boundary is
    // found by bisection in log scale.
    if let (Some(mut lo), Some(mut hi)) = (best.as_ref().map(|b| b.1), above) {
        for _ in 0..POLY_BISECTIONS {
            let mid = (lo * hi).sqrt();
            match attempt(mid) {
                Ok((log_det, data)) if best.as_ref().is_none_or(|b| log_det > b.0) => {
                    best = Some((log_det, mid, data));
                    lo = mid;
                }
                Ok(_) => break,
                Err(_) => hi = mid,
            }
        }
    }
    let best = best.map(|(l, _, d)| (l, d));
    let Some((_, data)) = best else {
        return Err(last_error.unwrap_or(Cause::Infeasible));
    };
    let (set, mut report) = synthesize_one(problem, j, opts, Some(&data), tube)?;
    report.sdps += sdps;
    Ok((set, report))
}

/// The regions the polynomial search tries, as multiples `γ` of the
/// linearization's set: the conditions hold on `{δᵀ X_lin⁻¹ δ ≤ γ}`, and
/// the set must lie inside it. Large regions see more of the nonlinearity;
/// small ones cap the set. Tried from large to small.
pub(super) const POLY_REGIONS: [f64; 12] = [
    4.0, 2.0, 1.0, 0.5, 0.25, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001,
];

/// Bisection steps between the best region of the grid and the failed one
/// above it.
pub(super) const POLY_BISECTIONS: usize = 5;

//! The sample time against the speed of polynomial dynamics (E0301): the
//! rate check validation applies to matrix dynamics, `dt·max|λ(A)| ≤ 10`,
//! with the Jacobian of the continuous field over the box around the safe
//! set instead of `A`. A `dt` meant in milliseconds and given in seconds
//! otherwise passes `check` with an Euler map no controller can use.
//!
//! The Jacobian `∂f/∂x + Σ_j u_j ∂g_j/∂x` is evaluated on a grid of the
//! box (five points per state, at most 4,096 points) with the input at the
//! corners and the center of its box. The largest `|λ|` found there is a
//! lower bound on the field's fastest rate over the box, so a refusal is
//! certain: some state the spec declares safe has a mode that `dt` is too
//! long for. Validation checks no more than that for matrix dynamics.

use mpcbf_dsl::problem::{ControlAffine, Method};
use mpcbf_dsl::validate::MAX_DT_RATE;
use mpcbf_dsl::{Code, Diagnostic, Problem, Sampling};
use nalgebra::DMatrix;

/// Grid points per state, and the most points in all.
const POINTS: usize = 5;
const MAX_POINTS: usize = 4096;

/// The fastest rate found: where, and `|λ|`.
struct Fastest {
    state: Vec<f64>,
    rate: f64,
}

/// E0301 for continuous-time polynomial dynamics whose `dt` is too long
/// for their fastest mode somewhere on the safe set's box; `None` when it
/// is not (or the spec has no polynomial field, no `dt`, or no box).
pub fn check(problem: &Problem) -> Option<Diagnostic> {
    let poly = problem.polynomial.as_ref()?;
    let Sampling::Continuous { dt } = problem.sampling() else {
        return None;
    };
    if problem.discretization.method != Method::Euler {
        return None;
    }
    let states = crate::certify::interval::safe_box(&problem.safe_set, problem.n())?;
    let fastest = fastest(&poly.written, &states, &inputs(problem))?;
    if !(dt * fastest.rate > MAX_DT_RATE) {
        return None;
    }
    let names = &problem.states;
    let at: Vec<String> = names
        .iter()
        .zip(&fastest.state)
        .map(|(n, v)| format!("{n} = {}", mpcbf_dsl::display::num(*v)))
        .collect();
    let span = problem.source.dt.unwrap_or_default();
    Some(
        Diagnostic::new(
            Code::BadTimeStep,
            format!(
                "dt = {dt} s is too large for these dynamics: at {} the field's Jacobian has a mode with |λ| = {:.3} 1/s, so dt·|λ| = {:.1}",
                at.join(", "),
                fastest.rate,
                dt * fastest.rate
            ),
            span,
            "too large",
        )
        .hint(format!(
            "a sample must be shorter than the fastest mode's time scale, dt·max|λ| ≤ {MAX_DT_RATE} over the safe set \
             (here dt ≤ {:.3} s); dt is the control period in seconds, not milliseconds",
            MAX_DT_RATE / fastest.rate
        )),
    )
}

/// The corners and the center of the input box.
fn inputs(problem: &Problem) -> Vec<Vec<f64>> {
    let (lo, hi) = (problem.u_lower(), problem.u_upper());
    let m = lo.len();
    let mut out = vec![lo.iter().zip(&hi).map(|(l, h)| 0.5 * (l + h)).collect()];
    if m <= 6 {
        for corner in 0..1usize << m {
            out.push(
                (0..m)
                    .map(|j| if corner >> j & 1 == 1 { hi[j] } else { lo[j] })
                    .collect(),
            );
        }
    }
    out
}

/// The largest `|λ|` of the Jacobian over the grid of `states` and the
/// inputs `us`; `None` when no point gives a finite one.
fn fastest(field: &ControlAffine, states: &[(f64, f64)], us: &[Vec<f64>]) -> Option<Fastest> {
    let n = states.len();
    let per = if POINTS.saturating_pow(n as u32) <= MAX_POINTS {
        POINTS
    } else {
        // The most points per state that keep the grid within MAX_POINTS.
        (2..POINTS)
            .rev()
            .find(|p| p.saturating_pow(n as u32) <= MAX_POINTS)
            .unwrap_or(1)
    };
    let total = per.saturating_pow(n as u32);
    let derivatives: Vec<Vec<_>> = (0..n)
        .map(|i| (0..n).map(|k| field.drift[i].derivative(k)).collect())
        .collect();
    let input_derivatives: Vec<Vec<Vec<_>>> = (0..n)
        .map(|i| {
            field.input[i]
                .iter()
                .map(|g| (0..n).map(|k| g.derivative(k)).collect())
                .collect()
        })
        .collect();
    let mut best: Option<Fastest> = None;
    for idx in 0..total {
        let mut r = idx;
        let x: Vec<f64> = states
            .iter()
            .map(|(lo, hi)| {
                let t = if per == 1 {
                    0.5
                } else {
                    (r % per) as f64 / (per - 1) as f64
                };
                r /= per;
                lo + t * (hi - lo)
            })
            .collect();
        for u in us {
            let jac = DMatrix::from_fn(n, n, |i, k| {
                let drift = derivatives[i][k].eval(&x);
                let input: f64 = input_derivatives[i]
                    .iter()
                    .zip(u)
                    .map(|(g, u)| g[k].eval(&x) * u)
                    .sum();
                drift + input
            });
            let Some(rate) = mpcbf_dsl::linalg::spectral_radius(&jac) else {
                continue;
            };
            if best.as_ref().is_none_or(|b| rate > b.rate) {
                best = Some(Fastest {
                    state: x.clone(),
                    rate,
                });
            }
        }
    }
    best
}

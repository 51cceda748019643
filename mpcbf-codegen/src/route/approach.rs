//! The approach to a launch point inside an island (docs/routing.md,
//! "Arrival"): how the route follower gets from anywhere in `C_j` into a
//! launch set `L = {(x − e)ᵀ P_j (x − e) ≤ ε}` around a point `e ≠ x̄_j`,
//! for the edges whose plans start at an exit point because no plan from
//! the center reaches the next island within N steps.
//!
//! Linear dynamics and a linear law only. There every point of the
//! segment from `x̄_j` to `x̄_k` is an equilibrium, `(r_θ, ū_θ)` with both
//! interpolated, and the law `u = ū_θ + K_j (x − r_θ)` gives
//! `x⁺ − r_θ = Φ (x − r_θ)`, `Φ = A + B K_j`: the island's own error map
//! about a moved reference. With `c_t = ‖P^{1/2} Φᵗ P^{−1/2}‖²` and
//! `‖·‖` the `P_j` norm, the follower
//!
//! 1. applies `C_j`'s law until `‖x − x̄_j‖ ≤ r/2`: at most
//!    `S = S_j((r/2)²)` steps ([`crate::route::launch::law_steps`]);
//! 2. moves the reference by `H` equal hops from `x̄_j` to `e`, each at most
//!    `r/2` long, hopping when `‖x − r_i‖ ≤ r/2`, so that after a hop
//!    `‖x − r_{i+1}‖ ≤ r`; the law about `r_{i+1}` then halves that within
//!    `T` steps (`c_T ≤ 1/4`) and never grows it (`c_t ≤ 1`, checked);
//! 3. is in `L` when the last hop is due (`‖x − e‖ ≤ r ≤ √ε`).
//!
//! So it is in `L` within `S + (H − 1) T` steps. Every state on the way is
//! within `r` of the segment, a ball inside `C_j` (`‖e − x̄_j‖ + r < 1`, so
//! safe by `C_j`'s certificate), and every input `ū_θ + K_j δ`, affine in
//! `θ` and `δ`, is checked against the box and the rows at both ends of
//! the segment for `‖δ‖ ≤ r` by its support function. The runtime verifies
//! every plan it applies anyway; this module proves the step count.

use mpcbf_runtime::MAX_HOPS;
use nalgebra::{DMatrix, DVector};

use crate::certify::certificate::MIN_MARGIN;
use crate::lower::Lowered;
use crate::route::graph::{Approach, LaunchPoint, exit_fraction};
use crate::route::launch::{self, MAX_LAW_STEPS, law_steps, linear_steps};

/// Where a launch point may sit on the way from `x̄_j` to the exit point,
/// as fractions of that way, tried for every edge from an exit point: the
/// exit point itself has the launch plans that exist, points further in
/// leave more room (`r`) for the approach.
pub const LAUNCH_POINTS: [f64; 4] = [1.0, 0.9, 0.75, 0.5];

/// The least `r` an approach may use: below it the hops would number in
/// the thousands, a bound of no use to anyone (and more than the runtime's
/// [`MAX_HOPS`], which no approach exceeds).
pub const MIN_RADIUS: f64 = 1e-3;

/// The candidate launch points of edge `j → k` ([`LAUNCH_POINTS`]), for
/// linear dynamics and a linear law; none otherwise, or where the
/// interpolated input is no equilibrium input to rounding.
pub fn launch_points(l: &Lowered, j: usize, k: usize) -> Vec<LaunchPoint> {
    let (a, b) = (&l.sets[j], &l.sets[k]);
    if l.map.is_some() || a.law.is_some() {
        return Vec::new();
    }
    let (nx, nu) = (l.dims.nx, l.dims.nu);
    let full = exit_fraction(l, j, k);
    LAUNCH_POINTS
        .iter()
        .filter_map(|f| {
            let theta = f * full;
            let point: Vec<f64> = (0..nx)
                .map(|i| a.center[i] + theta * (b.center[i] - a.center[i]))
                .collect();
            let input: Vec<f64> = (0..nu)
                .map(|i| a.input[i] + theta * (b.input[i] - a.input[i]))
                .collect();
            let scale = 1.0 + point.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let rest = (0..nx).all(|i| {
                let next = l.c_d[i]
                    + (0..nx).map(|c| l.a_d[i * nx + c] * point[c]).sum::<f64>()
                    + (0..nu).map(|c| l.b_d[i * nu + c] * input[c]).sum::<f64>();
                (next - point[i]).abs() <= 1e-9 * scale
            });
            rest.then_some(LaunchPoint { point, input })
        })
        .collect()
}

/// The approach of island `j` to launch point `e` whose launch level is
/// `eps`, or `None` when no radius of at least [`MIN_RADIUS`] passes the
/// checks of the module's docs.
pub fn approach(l: &Lowered, j: usize, e: &LaunchPoint, eps: f64) -> Option<Approach> {
    let set = &l.sets[j];
    if l.map.is_some() || set.law.is_some() {
        return None;
    }
    let (nx, nu) = (l.dims.nx, l.dims.nu);
    let p = DMatrix::from_row_slice(nx, nx, &set.p);
    let p_inv = p.clone().cholesky()?.inverse();
    let gain = DMatrix::from_row_slice(nu, nx, &set.k);
    let off = DVector::from_iterator(nx, (0..nx).map(|i| e.point[i] - set.center[i]));
    let dist = off.dot(&(&p * &off)).max(0.0).sqrt();
    // Below √ε by a hair, so that r² ≤ ε holds after rounding too; and `ū + K δ`
    // admissible for `‖δ‖ ≤ r` at both ends of the segment.
    let mut radius = (1.0 - dist - MIN_MARGIN).min(eps.sqrt() * (1.0 - 1e-9));
    for u in [&set.input, &e.input] {
        radius = radius.min(input_radius(l, &gain, &p_inv, u)?);
    }
    if !(radius >= MIN_RADIUS) {
        return None;
    }
    // T: c_T ≤ 1/4, with c_t ≤ 1 on the way (the error never leaves its
    // ball while it halves).
    // The references' residuals are affine in θ, so their norm is at most
    // the larger of the ends'; relative to the radius the law starts from.
    let residual = launch::residual_norm(l, j, &set.center, &set.input)?
        .max(launch::residual_norm(l, j, &e.point, &e.input)?);
    let wait = linear_steps(l, j, 0.25, true, residual / radius)?;
    let settle = law_steps(l, j, 0.25 * radius * radius)?;
    // Hops of at most r/2 each: ‖e − x̄_j‖ / H ≤ r/2.
    let hops = ((2.0 * dist / radius) * (1.0 + 1e-9)).ceil().max(1.0);
    if !(hops <= MAX_HOPS as f64) {
        return None;
    }
    let hops = hops as usize;
    // The references `r_i = x̄_j + (i/H)(e − x̄_j)` with their inputs, all
    // of radius r, and `e` itself last.
    let mut refs = Vec::with_capacity(hops * (nx + nu + 1));
    for i in 1..=hops {
        let theta = i as f64 / hops as f64;
        if i == hops {
            refs.extend(&e.point);
            refs.extend(&e.input);
        } else {
            refs.extend((0..nx).map(|q| set.center[q] + theta * (e.point[q] - set.center[q])));
            refs.extend((0..nu).map(|q| set.input[q] + theta * (e.input[q] - set.input[q])));
        }
        refs.push(radius);
    }
    let a = Approach {
        radius,
        hops,
        settle,
        wait,
        travel: hops.saturating_sub(1).saturating_mul(wait),
        refs,
    };
    (a.steps() <= MAX_LAW_STEPS).then_some(a)
}

/// The largest `r` with `ū + K δ` admissible for `‖δ‖_P ≤ r`, bound by
/// bound and row by row ([`bounded_by`]; the support of `aᵀKδ` is
/// `r ‖Kᵀa‖_{P⁻¹}`); `None` where `ū` itself is not admissible. With a
/// tube, admissible at every stage of a steering rollout: each bound and
/// row tightened by its largest `T_t` ([`steering_tightening`]).
pub(crate) fn input_radius(
    l: &Lowered,
    gain: &DMatrix<f64>,
    p_inv: &DMatrix<f64>,
    u: &[f64],
) -> Option<f64> {
    let nu = l.dims.nu;
    let (tight, row_tight) = steering_tightening(l);
    let support = |a: &DVector<f64>| a.dot(&(p_inv * a)).max(0.0).sqrt();
    let mut radius = f64::INFINITY;
    for (i, ((u, lo), hi)) in u.iter().zip(&l.u_lower).zip(&l.u_upper).enumerate() {
        let reach = support(&gain.row(i).transpose());
        for room in [u - lo - tight[i], hi - u - tight[i]] {
            radius = radius.min(bounded_by(room, reach)?);
        }
    }
    let rows = l.input_rows.chunks(nu).zip(&l.input_rows_rhs);
    for ((row, rhs), t) in rows.zip(&row_tight) {
        let a = DVector::from_row_slice(row);
        let value: f64 = row.iter().zip(u).map(|(a, u)| a * u).sum();
        radius = radius.min(bounded_by(
            rhs - value - t,
            support(&(gain.transpose() * &a)),
        )?);
    }
    Some(radius)
}

/// The tube's largest tightening over the horizon's stages, of every input
/// bound and of every input row (zeros without a tube): a steering step
/// rolls a law out for N stages, and the runtime verifies stage `t` with
/// `T_t`.
pub(crate) fn steering_tightening(l: &Lowered) -> (Vec<f64>, Vec<f64>) {
    let (nu, rows, n) = (l.dims.nu, l.dims.n_rows, l.dims.horizon);
    let widest = |table: &[f64], width: usize| -> Vec<f64> {
        (0..width)
            .map(|i| {
                (0..n)
                    .filter_map(|t| table.get(t * width + i))
                    .fold(0.0f64, |m, v| m.max(*v))
            })
            .collect()
    };
    match &l.tube {
        Some(t) => (widest(&t.inputs, nu), widest(&t.rows, rows)),
        None => (vec![0.0; nu], vec![0.0; rows]),
    }
}

/// The radius a bound's `room` at the reference allows at a support
/// `reach`: `(room − MIN_MARGIN) / reach`; unlimited for a row the law does
/// not move, if the reference's input itself is admissible (an island
/// whose equilibrium input lies on a bound has such a law).
pub(crate) fn bounded_by(room: f64, reach: f64) -> Option<f64> {
    if reach > 0.0 {
        let r = (room - MIN_MARGIN) / reach;
        (r >= 0.0).then_some(r)
    } else {
        (room >= 0.0).then_some(f64::INFINITY)
    }
}

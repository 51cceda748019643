//! The approach to a launch point for polynomial dynamics (docs/routing.md,
//! "Arrival"): [`crate::route::approach`]'s argument where the equilibrium
//! manifold is curved, so the references are equilibria solved on it, not
//! points of a segment.
//!
//! **The curve.** From `x̄_j` toward `x̄_k` (or a launch point `e`), with
//! `d` the chord's direction: the equilibrium `(x, ū)`,
//! `F(x, ū) = x`, whose projection on the chord is the chord's point
//! `p_θ`, i.e. `dᵀ(x − p_θ) = 0`. It is solved by Newton's method
//! (least-norm steps, so any number of inputs), continued from the last
//! point. Launch points are such equilibria at [`LAUNCH_POINTS`] of the
//! way to where the curve leaves `C_j` (pulled in by `EXIT_SHRINK`).
//!
//! **The hops.** The references `r_1 … r_H = e` are the curve's points at
//! `θ = i/H`, with `H` the least that makes every hop at most `r/2` long
//! in `P_j`'s norm. Then, as for linear dynamics, with `‖·‖` that norm:
//!
//! 1. `C_j`'s law takes every state of `C_j` to `‖x − x̄_j‖ ≤ r/2` within
//!    `S = S_j((r/2)²)` steps (its contraction certificate);
//! 2. a hop is taken once `‖x − r_i‖ ≤ r/2`, so `‖x − r_{i+1}‖ ≤ r` after
//!    it; the law `u = ū_i + K_j (x − r_i)` about each reference keeps the
//!    error `δ` in its `r`-ball and halves it within `T` steps;
//! 3. at the last hop `‖x − e‖ ≤ r ≤ √ε`: the launch set.
//!
//! Step 2 is where the curve matters. About `r_i` the error map is
//! `δ⁺ = J δ + q(δ) + c`, `J` the closed loop's Jacobian there, `q` its
//! terms of degree ≥ 2 (expanded exactly) and `c` the rounding of the
//! equilibrium. With `σ = ‖P^{1/2} J P^{−1/2}‖₂` and `|δ_c| ≤ b √(P⁻¹)_cc`
//! on `‖δ‖ ≤ b`, `‖δ⁺‖ ≤ β(b) = σ b + Σ_i √P_ii (|c_i| + Σ_α |q_α| w(b)^α)`,
//! increasing in `b`. `β(r) ≤ r` keeps the ball; iterating `β` from `r`
//! until it is at most `r/2` gives `T_i`, and `T = max T_i`.
//!
//! Every state on the way is within `r` of a reference, a ball inside
//! `C_j` (`‖r_i − x̄_j‖ + r < 1`, so safe by `C_j`'s certificate), and
//! every input `ū_i + K_j δ` is checked against the box and the rows for
//! `‖δ‖ ≤ r` by its support function at every reference. The bound is
//! `S + (H − 1) T` steps. The runtime verifies every plan it applies; this
//! module proves the count.

use mpcbf_runtime::MAX_HOPS;
use nalgebra::{DMatrix, DVector};

use crate::certify::certificate::MIN_MARGIN;
use crate::lower::{Lowered, MapData};
use crate::route::approach::{LAUNCH_POINTS, MIN_RADIUS, input_radius, steering_tightening};
use crate::route::graph::{Approach, EXIT_SHRINK, EdgePlan, LaunchPoint};
use crate::route::launch::{MAX_LAW_STEPS, Stage, law_steps, power, stage};

/// Newton steps per curve point.
const NEWTON_STEPS: usize = 30;

/// Newton has converged when `‖F(x, ū) − x‖∞ ≤ TOL (1 + ‖x‖∞)`, as for the
/// `auto` points of polynomial dynamics.
const TOL: f64 = 1e-13;

/// Points per unit of `θ` on the scan for the curve's exit from `C_j`.
const SCAN: usize = 64;

/// The equilibrium on the curve whose projection on the chord from `from`
/// to `to` is `from + θ (to − from)`, by Newton from `start`.
fn solve(
    map: &MapData,
    from: &[f64],
    to: &[f64],
    theta: f64,
    start: &LaunchPoint,
) -> Option<LaunchPoint> {
    let (nx, nu) = (from.len(), start.input.len());
    let d = DVector::from_iterator(nx, (0..nx).map(|i| to[i] - from[i]));
    let p: Vec<f64> = (0..nx).map(|i| from[i] + theta * d[i]).collect();
    let (mut x, mut u) = (start.point.clone(), start.input.clone());
    for _ in 0..NEWTON_STEPS {
        let xu: Vec<f64> = x.iter().chain(&u).copied().collect();
        let mut r = DVector::zeros(nx + 1);
        let mut jac = DMatrix::zeros(nx + 1, nx + nu);
        for i in 0..nx {
            r[i] = map.step[i].eval(&xu) - x[i];
            for c in 0..nx {
                jac[(i, c)] = map.jac_x[i * nx + c].eval(&xu) - if i == c { 1.0 } else { 0.0 };
            }
            for c in 0..nu {
                jac[(i, nx + c)] = map.jac_u[i * nu + c].eval(&xu);
            }
            r[nx] += d[i] * (x[i] - p[i]);
            jac[(nx, i)] = d[i];
        }
        if !r.iter().all(|v| v.is_finite()) {
            return None;
        }
        let size = x.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let on_chord = r[nx].abs() <= TOL * size * d.norm().max(1.0);
        if r.rows(0, nx).amax() <= TOL * size && on_chord {
            return Some(LaunchPoint { point: x, input: u });
        }
        let step = jac.svd(true, true).solve(&(-r), 1e-12).ok()?;
        for i in 0..nx {
            x[i] += step[i];
        }
        for i in 0..nu {
            u[i] += step[nx + i];
        }
    }
    None
}

/// `‖x − c‖` in `P`'s norm.
fn distance(p: &DMatrix<f64>, x: &[f64], c: &[f64]) -> f64 {
    let v = DVector::from_iterator(x.len(), x.iter().zip(c).map(|(x, c)| x - c));
    v.dot(&(p * &v)).max(0.0).sqrt()
}

/// Whether `ū` is admissible with [`MIN_MARGIN`] of room, with a tube at
/// every stage of a steering rollout ([`steering_tightening`]).
fn admissible(l: &Lowered, u: &[f64]) -> bool {
    let nu = u.len();
    let (tight, row_tight) = steering_tightening(l);
    let boxed = u
        .iter()
        .zip(l.u_lower.iter().zip(&l.u_upper))
        .zip(&tight)
        .all(|((u, (lo, hi)), t)| u - lo - t >= MIN_MARGIN && hi - u - t >= MIN_MARGIN);
    boxed
        && l.input_rows
            .chunks(nu.max(1))
            .zip(&l.input_rows_rhs)
            .zip(&row_tight)
            .all(|((row, rhs), t)| {
                rhs - t - row.iter().zip(u).map(|(a, u)| a * u).sum::<f64>() >= MIN_MARGIN
            })
}

/// The candidate launch points of edge `j → k` for polynomial dynamics and
/// a linear law: equilibria on the curve toward `x̄_k` at [`LAUNCH_POINTS`]
/// of the way to where it leaves `C_j` (pulled in to `EXIT_SHRINK` of the
/// set's radius), each with an admissible input; none where the curve
/// cannot be followed.
pub fn launch_points(l: &Lowered, j: usize, k: usize) -> Vec<LaunchPoint> {
    let (Some(map), a) = (l.map.as_ref(), &l.sets[j]) else {
        return Vec::new();
    };
    if a.law.is_some() {
        return Vec::new();
    }
    let nx = l.dims.nx;
    let p = DMatrix::from_row_slice(nx, nx, &a.p);
    let (from, to) = (&a.center, &l.sets[k].center);
    let center = LaunchPoint {
        point: a.center.clone(),
        input: a.input.clone(),
    };
    // Scan out from the center to the first point past the shrunk
    // boundary, then bisect between it and the last one inside.
    let mut last = (0.0, center.clone());
    let mut past = None;
    for i in 1..=SCAN {
        let theta = i as f64 / SCAN as f64;
        let Some(q) = solve(map, from, to, theta, &last.1) else {
            return Vec::new();
        };
        if distance(&p, &q.point, from) > EXIT_SHRINK {
            past = Some(theta);
            break;
        }
        last = (theta, q);
    }
    let (lo, hi) = match past {
        Some(hi) => (last.0, hi),
        // The whole way lies in C_j: the launch points are on the way to
        // `x̄_k` itself.
        None => (1.0, 1.0),
    };
    let (mut lo, mut hi, mut inner) = (lo, hi, last.1);
    for _ in 0..40 {
        if hi - lo <= 1e-12 {
            break;
        }
        let mid = 0.5 * (lo + hi);
        match solve(map, from, to, mid, &inner) {
            Some(q) if distance(&p, &q.point, from) <= EXIT_SHRINK => {
                lo = mid;
                inner = q;
            }
            Some(_) => hi = mid,
            None => return Vec::new(),
        }
    }
    LAUNCH_POINTS
        .iter()
        .filter_map(|f| {
            let q = if *f == 1.0 {
                inner.clone()
            } else {
                solve(map, from, to, f * lo, &center)?
            };
            admissible(l, &q.input).then_some(q)
        })
        .collect()
}

/// How fast the radii may grow with the distance left to `e`, tried in
/// order: `r(q) ≤ r_H + κ ‖e − q‖`. Large radii near the center make long
/// hops; `κ = 0` is a constant radius, as for linear dynamics.
const GROWTH: [f64; 4] = [0.5, 0.25, 0.1, 0.0];

/// The approach of island `j` to launch point `e` whose launch level is
/// `eps`, or `None` when no radius of at least [`MIN_RADIUS`] passes the
/// checks of the module's docs.
pub fn approach(l: &Lowered, j: usize, e: &LaunchPoint, eps: f64) -> Option<Approach> {
    let (Some(map), set) = (l.map.as_ref(), &l.sets[j]) else {
        return None;
    };
    if set.law.is_some() {
        return None;
    }
    let (nx, nu) = (l.dims.nx, l.dims.nu);
    let p = DMatrix::from_row_slice(nx, nx, &set.p);
    let p_inv = p.clone().cholesky()?.inverse();
    let gain = DMatrix::from_row_slice(nu, nx, &set.k);
    // The radius a reference allows: its ball inside C_j, and the law's
    // inputs admissible on it.
    let allowed = |q: &LaunchPoint| -> Option<f64> {
        let inside = 1.0 - distance(&p, &q.point, &set.center) - MIN_MARGIN;
        Some(inside.min(input_radius(l, &gain, &p_inv, &q.input)?))
    };
    // At `e`, below √ε by a hair, so that r² ≤ ε holds after rounding too.
    let last = allowed(e)?.min(eps.sqrt() * (1.0 - 1e-9));
    if !(last >= MIN_RADIUS) {
        return None;
    }
    let center = LaunchPoint {
        point: set.center.clone(),
        input: set.input.clone(),
    };
    GROWTH.iter().find_map(|&kappa| {
        let radius_at = |q: &LaunchPoint| -> Option<f64> {
            Some(allowed(q)?.min(last + kappa * distance(&p, &e.point, &q.point)))
        };
        let first = radius_at(&center)?;
        if !(first >= MIN_RADIUS) {
            return None;
        }
        let refs = hops(map, &p, &center, first, e, last, &radius_at)?;
        let mut wait = 0;
        let mut travel = 0usize;
        for (q, r) in &refs[..refs.len() - 1] {
            let t = descent_steps(l, &gain, &p, &p_inv, q, *r, 0.5 * r)?;
            wait = wait.max(t);
            travel = travel.checked_add(t)?;
        }
        let settle = settle_steps(l, j, &gain, &p, &p_inv, &center, first)?;
        let a = Approach {
            radius: first,
            hops: refs.len(),
            settle,
            wait,
            travel,
            refs: refs
                .into_iter()
                .flat_map(|(q, r)| q.point.into_iter().chain(q.input).chain([r]))
                .collect(),
        };
        (a.steps() <= MAX_LAW_STEPS).then_some(a)
    })
}

/// The references `(r_i, ρ_i)`, `i = 1 … H`, from the center (radius
/// `first`) to `e` (radius `last`): each the furthest point of the curve
/// with `‖r_{i+1} − r_i‖ + ρ_i/2 ≤ ρ_{i+1}`, found by bisection, so that an
/// error within `ρ_i/2` of `r_i` is within `ρ_{i+1}` of the next; `e` as
/// soon as it is such a point. `None` when the curve cannot be followed, a
/// bisection makes no progress, or it takes more than [`MAX_HOPS`].
fn hops(
    map: &MapData,
    p: &DMatrix<f64>,
    center: &LaunchPoint,
    first: f64,
    e: &LaunchPoint,
    last: f64,
    radius_at: &impl Fn(&LaunchPoint) -> Option<f64>,
) -> Option<Vec<(LaunchPoint, f64)>> {
    let mut out: Vec<(LaunchPoint, f64)> = Vec::new();
    let (mut theta, mut cur, mut rho) = (0.0, center.clone(), first);
    while out.len() < MAX_HOPS {
        if distance(p, &e.point, &cur.point) + 0.5 * rho <= last {
            out.push((e.clone(), last));
            return Some(out);
        }
        let reaches = |q: &LaunchPoint| -> Option<f64> {
            let r = radius_at(q)?;
            (distance(p, &q.point, &cur.point) + 0.5 * rho <= r).then_some(r)
        };
        let (mut lo, mut hi) = (theta, 1.0);
        let mut best: Option<(LaunchPoint, f64)> = None;
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            let start = best.as_ref().map_or(&cur, |b| &b.0);
            let q = solve(map, &center.point, &e.point, mid, start)?;
            match reaches(&q) {
                Some(r) => {
                    lo = mid;
                    best = Some((q, r));
                }
                None => hi = mid,
            }
        }
        let (q, r) = best?;
        if !(lo > theta + 1e-9) {
            return None;
        }
        (theta, cur, rho) = (lo, q.clone(), r);
        out.push((q, r));
    }
    None
}

/// Levels `v` at which the settling phase may hand over from `C_j`'s
/// contraction certificate to the law's own descent about the center.
const HANDOVER: [f64; 8] = [1.0, 0.5, 0.25, 0.1, 0.05, 0.02, 0.01, 0.005];

/// `S`: the steps within which `C_j`'s law takes every state of `C_j` to
/// `‖x − x̄_j‖ ≤ r/2`. The contraction certificate's `V⁺ ≤ λV + μ` stops
/// at `μ/(1 − λ)`, often above `(r/2)²`; below a handover level `v` the
/// descent `β` about the center (the reference `r_0`) goes on. The fewest
/// steps over [`HANDOVER`].
fn settle_steps(
    l: &Lowered,
    j: usize,
    gain: &DMatrix<f64>,
    p: &DMatrix<f64>,
    p_inv: &DMatrix<f64>,
    center: &LaunchPoint,
    r: f64,
) -> Option<usize> {
    let target = 0.25 * r * r;
    let direct = law_steps(l, j, target);
    HANDOVER
        .iter()
        .filter(|&&v| v > target)
        .filter_map(|&v| {
            let first = if v >= 1.0 { 0 } else { law_steps(l, j, v)? };
            let rest = descent_steps(l, gain, p, p_inv, center, v.sqrt(), 0.5 * r)?;
            first.checked_add(rest)
        })
        .chain(direct)
        .min()
}

/// The steps within which the law about the equilibrium `q` takes an error
/// of `‖δ‖ ≤ r` to `‖δ‖ ≤ to`, never leaving the `r`-ball (the
/// module's `β`): `T_i` with `to = r/2`. `None` when the ball
/// is not kept, or the descent stalls above `to` or takes more than
/// [`MAX_LAW_STEPS`].
fn descent_steps(
    l: &Lowered,
    gain: &DMatrix<f64>,
    p: &DMatrix<f64>,
    p_inv: &DMatrix<f64>,
    q: &LaunchPoint,
    r: f64,
    to: f64,
) -> Option<usize> {
    let nx = l.dims.nx;
    // The reference as a one-stage plan that stays put: `stage` expands
    // δ ↦ F(r + δ, ū + K δ) − r exactly.
    let plan = EdgePlan {
        inputs: q.input.clone(),
        states: q.point.iter().chain(&q.point).copied().collect(),
        point_input: q.input.clone(),
        approach: None,
    };
    let s: Stage = stage(l, gain, &plan, 0);
    let chol = p.clone().cholesky()?;
    let lt = chol.l().transpose();
    let whitened = &lt * &s.jac * lt.clone().try_inverse()?;
    let sigma = whitened.singular_values().max() * (1.0 + 1e-9);
    let diag_p: Vec<f64> = (0..nx).map(|i| p[(i, i)].max(0.0).sqrt()).collect();
    let diag_inv: Vec<f64> = (0..nx).map(|i| p_inv[(i, i)].max(0.0).sqrt()).collect();
    let beta = |b: f64| -> f64 {
        let w: Vec<f64> = diag_inv.iter().map(|v| b * v).collect();
        let rest: f64 = (0..nx)
            .map(|i| {
                let higher: f64 = s.higher[i].iter().map(|(c, m)| c * power(&w, m)).sum();
                diag_p[i] * (s.constant[i] + higher)
            })
            .sum();
        sigma * b + rest
    };
    if !(beta(r) <= r) {
        return None;
    }
    let mut b = r;
    for t in 1..=MAX_LAW_STEPS {
        let next = beta(b);
        if next <= to {
            return Some(t);
        }
        // Stalled above `to`: the remainder's fixed point is too high.
        if !(next < b * (1.0 - 1e-12)) {
            return None;
        }
        b = next;
    }
    None
}

//! Contraction claims: every set's local law satisfies
//! `V(δ⁺) ≤ λ·V(δ) + μ` on the set, `V(δ) = δᵀPδ`, with `λ < 1`
//! (docs/certificate.md, "Contraction"). Invariance (`V(δ⁺) ≤ 1`) proves
//! that the law keeps the set; this proves that it brings the state to the
//! center, and how fast: [`Contraction::steps_within`].
//!
//! - Linear dynamics: `δ⁺ = r + A_cl δ` with the equilibrium's residual `r`,
//!   so `V(δ⁺) ≤ (1 + η)ρ²V(δ) + (1 + 1/η)‖r‖²_P` for every `η > 0`, with
//!   `ρ = ‖A_cl‖_P`, the number invariance is checked with. A claim
//!   `(λ, μ)` holds when `ρ² < λ − MIN_MARGIN` and `μ ≥ (1 + 1/η)‖r‖²_P`
//!   for `(1 + η)ρ² = λ − MIN_MARGIN`; no further certificate is stored.
//! - Polynomial dynamics: an SOS certificate of
//!   `λ·δᵀPδ + μ − V(δ⁺) ≥ 0` on `{δᵀPδ ≤ 1}`, checked like every other
//!   with tracked rounding (`crate::certify::sos::proven_margin`). `μ > 0` is
//!   needed there: the polynomial vanishes at the center otherwise, and no
//!   Gram matrix with room could prove it.
//!
//! Synthesis makes the claims (`synth::contraction`); this module only
//! checks them, without the solver.

use mpcbf_dsl::Problem;
use nalgebra::{DMatrix, DVector};

use crate::certify::certificate::{CertifiedSet, Contraction, MIN_MARGIN, Rate};
use crate::certify::linalg::max_eig;
use crate::certify::polynomial_loop;
use crate::certify::rigor::Tracked;
use crate::certify::sos;

/// A linear set's closed loop `δ⁺ = r + A_cl δ` and its norms in `P`.
pub struct LinearLoop {
    /// `A_cl = A + BK`.
    pub a_cl: DMatrix<f64>,
    /// The equilibrium's residual `r = A x̄ + B ū + c − x̄`.
    pub residual: DVector<f64>,
    /// `ρ = ‖A_cl‖_P`; NaN if `P` has no Cholesky factor.
    pub rho: f64,
    /// `‖r‖_P`.
    pub r_p: f64,
    /// Proven upper bounds of `ρ` and `‖r‖_P` for the exact stored
    /// numbers ([`proven_rho`], [`proven_residual`]); NaN where no proof
    /// went through. The contraction claim is made and checked with these:
    /// where `r` is rounding, its f64 value says nothing about the exact one.
    pub rho_bound: f64,
    /// See [`LinearLoop::rho_bound`].
    pub r_p_bound: f64,
}

/// The closed loop of a set of linear dynamics, `None` if the Cholesky
/// factor of `P` cannot be inverted.
pub fn linear_loop(problem: &Problem, set: &CertifiedSet) -> Option<LinearLoop> {
    let d = &problem.discrete;
    let p = &set.x_inv;
    let center = DVector::from_column_slice(&set.center);
    let ubar = DVector::from_column_slice(&set.input);
    let a_cl = &d.a + &d.b * &set.k;
    let r = &d.a * &center + &d.b * &ubar + DVector::from_column_slice(&d.c) - &center;
    let r_p = (r.transpose() * p * &r)[(0, 0)].max(0.0).sqrt();
    let rho = match nalgebra::Cholesky::new(p.clone()) {
        Some(chol) => {
            // λ_max(L⁻¹ A_clᵀ P A_cl L⁻ᵀ) = ρ²
            let linv = chol.l().try_inverse()?;
            let t = &linv * a_cl.transpose() * p * &a_cl * linv.transpose();
            max_eig(&t).max(0.0).sqrt()
        }
        None => f64::NAN,
    };
    let rho_bound = proven_rho(problem, set, &a_cl, rho).unwrap_or(f64::NAN);
    let r_p_bound = proven_residual(problem, set).unwrap_or(f64::NAN);
    Some(LinearLoop {
        a_cl,
        residual: r,
        rho,
        r_p,
        rho_bound,
        r_p_bound,
    })
}

/// An upper bound of `‖A_cl‖_P` for the exact `A_cl = A + BK` of the stored
/// numbers: the least `τ = ρ̃²(1 + s) + s` (`s` from 10⁻¹⁵ up) for which
/// `τP − A_clᵀ P A_cl ⪰ 0` is proven, its f64 value `M̃` carrying the
/// entrywise error bound `E` (of `A_cl` itself, the products and the
/// subtraction) and [`crate::certify::rigor::proves_psd_above`] proving
/// `M̃ ⪰ ‖E‖_∞ I`. Returns `√τ`, rounded up.
pub fn proven_rho(
    problem: &Problem,
    set: &CertifiedSet,
    a_cl: &DMatrix<f64>,
    rho: f64,
) -> Option<f64> {
    use crate::certify::rigor::outward;
    use crate::certify::tube::linear::product_bound;
    let d = &problem.discrete;
    let p = &set.x_inv;
    let n = p.nrows();
    if !rho.is_finite() {
        return None;
    }
    let nu = d.b.ncols();
    let up = crate::certify::interval::up;
    // |A_cl − fl(A + BK)| ≤ γ_{m+1}(|A| + |B||K|).
    let g = crate::certify::rigor::gamma(nu as u64 + 1);
    let r_a = (d.a.abs() + product_bound(&d.b, &set.k)).map(|v| outward(v * g, 1));
    let (pa, aa) = (p.abs(), a_cl.abs());
    let m_aa = (aa.transpose() * &pa * &aa).map(|v| outward(v, 2 * n));
    let m_ra = (r_a.transpose() * &pa * &aa).map(|v| outward(v, 2 * n));
    let m_rr = (r_a.transpose() * &pa * &r_a).map(|v| outward(v, 2 * n));
    let s_mat = a_cl.transpose() * p * a_cl;
    let g2 = crate::certify::rigor::gamma(2 * n as u64 + 2);
    for s in [1e-15, 1e-13, 1e-11, 1e-9] {
        let tau = up(rho * rho * (1.0 + s) + s);
        let m = DMatrix::from_fn(n, n, |i, j| {
            let (i, j) = if i <= j { (i, j) } else { (j, i) };
            tau * p[(i, j)] - s_mat[(i, j)]
        });
        let e = DMatrix::from_fn(n, n, |i, j| {
            let rounding = up(g2 * up(m_aa[(i, j)] + up(tau * pa[(i, j)])));
            up(up(rounding + m_ra[(i, j)]) + up(m_ra[(j, i)] + m_rr[(i, j)]))
        });
        let e_norm = (0..n)
            .map(|i| (0..n).fold(0.0, |acc, j| up(acc + e[(i, j)])))
            .fold(0.0, f64::max);
        if crate::certify::rigor::proves_psd_above(&m, e_norm) {
            return Some(up(
                tau.sqrt() * (1.0 + 2.0 * crate::certify::rigor::UNIT_ROUNDOFF)
            ));
        }
    }
    None
}

/// An upper bound of `‖r‖_P` for the exact residual
/// `r = A x̄ + B ū + c − x̄` of the stored numbers
/// ([`crate::certify::rigor::residual_bound`]).
pub fn proven_residual(problem: &Problem, set: &CertifiedSet) -> Option<f64> {
    let d = &problem.discrete;
    crate::certify::rigor::residual_bound(&d.a, &d.b, &d.c, &set.center, &set.input, &set.x_inv)
}

/// The relative slack a linear claim leaves above `ρ²`, so that `μ` stays
/// small: `η ≈ 10⁻⁶` makes `μ ≈ 2·10⁶ ‖r‖²_P`, and `‖r‖_P` is rounding.
const LINEAR_SLACK: f64 = 1e-6;

/// The claim synthesis makes for a linear set, or `None` if `ρ` leaves no
/// room below 1.
pub fn linear_claim(rho: f64, r_p: f64) -> Option<Contraction> {
    let rho2 = rho * rho;
    let lambda = rho2 + LINEAR_SLACK * (1.0 - rho2) + 2.0 * MIN_MARGIN;
    if !(lambda < 1.0 && r_p.is_finite()) {
        return None;
    }
    let mu = 2.0 * linear_mu_needed(lambda, rho2, r_p);
    Some(Contraction {
        lambda,
        mu,
        sos: None,
    })
}

/// The `μ` a linear claim with this `λ` needs: `(1 + 1/η)‖r‖²_P` with
/// `(1 + η)ρ² = λ − MIN_MARGIN` (and `‖r‖²_P` for a dead-beat law).
fn linear_mu_needed(lambda: f64, rho2: f64, r_p: f64) -> f64 {
    if rho2 == 0.0 {
        return r_p * r_p;
    }
    let eta = (lambda - MIN_MARGIN) / rho2 - 1.0;
    (1.0 + 1.0 / eta) * r_p * r_p
}

/// The margin of a linear claim: positive beyond [`MIN_MARGIN`] when it
/// holds (see the module documentation).
pub fn linear_margin(c: &Contraction, rho: f64, r_p: f64) -> f64 {
    if c.sos.is_some() || !(c.lambda.is_finite() && c.mu >= 0.0 && c.mu.is_finite()) {
        return f64::NAN;
    }
    let rho2 = rho * rho;
    let room = c.lambda - MIN_MARGIN - rho2;
    if !(room > 0.0) {
        return room;
    }
    let short = c.mu - linear_mu_needed(c.lambda, rho2, r_p);
    if !(short >= 0.0) {
        return short.min(0.0);
    }
    room.min(1.0 - c.lambda)
}

/// `λ·δᵀPδ + μ − V(δ⁺)` with tracked rounding, `δ⁺` the map `next`.
pub fn polynomial(next: &[Tracked], p: &DMatrix<f64>, lambda: f64, mu: f64) -> Tracked {
    let n = p.nrows();
    let v = polynomial_loop::value_polynomial(next, p);
    let quad = Tracked::constant(n, 1.0).sub(&Tracked::exact(&sos::h_poly(p)));
    quad.scale(lambda).add(&Tracked::constant(n, mu)).sub(&v)
}

/// The exact closed-loop map of a set of polynomial dynamics, in `δ`.
pub fn next_of(map: &mpcbf_dsl::problem::ControlAffine, set: &CertifiedSet) -> Vec<Tracked> {
    let law = polynomial_loop::law(&set.k, set.law.as_deref());
    polynomial_loop::deviation_map(map, &set.center, &set.input, &law)
}

/// The margin of a polynomial claim (its SOS certificate, [`sos::proven_margin`]).
pub fn polynomial_margin(
    c: &Contraction,
    map: &mpcbf_dsl::problem::ControlAffine,
    set: &CertifiedSet,
) -> f64 {
    let Some(cert) = &c.sos else {
        return f64::NAN;
    };
    if !(c.lambda < 1.0 && c.lambda.is_finite() && c.mu >= 0.0 && c.mu.is_finite()) {
        return f64::NAN;
    }
    let q = polynomial(&next_of(map, set), &set.x_inv, c.lambda, c.mu);
    let d = sos::degree_for(q.value.degree());
    sos::proven_margin(&q, &set.x_inv, &cert.s_factor, &cert.gram, d, MIN_MARGIN)
        .min(1.0 - c.lambda)
}

/// The verified rate of a set's claim, `Ok(None)` without one, `Err` with
/// the failed margin. A linear set without a stored claim (an older
/// certificate) gets the one synthesis would make, derived from `ρ` and
/// `‖r‖_P` like everything else verification reports, so the same `P` and
/// `K` give the same rate whatever layout they were stored in.
pub fn verify(
    problem: &Problem,
    set: &CertifiedSet,
    rho_r: Option<(f64, f64)>,
) -> Result<Option<Rate>, f64> {
    let derived;
    let c = match (&set.contraction, &problem.polynomial, rho_r) {
        (Some(c), _, _) => c,
        (None, None, Some((rho, r_p))) => match linear_claim(rho, r_p) {
            Some(c) => {
                derived = c;
                &derived
            }
            None => return Ok(None),
        },
        (None, _, _) => return Ok(None),
    };
    let margin = match (&problem.polynomial, rho_r) {
        (Some(poly), _) => polynomial_margin(c, &poly.discrete, set),
        (None, Some((rho, r_p))) => linear_margin(c, rho, r_p),
        (None, None) => f64::NAN,
    };
    if margin > MIN_MARGIN {
        Ok(Some(Rate {
            lambda: c.lambda,
            mu: c.mu,
            margin,
        }))
    } else if set.contraction.is_none() {
        // A derived claim that does not verify is no claim, not a failure.
        Ok(None)
    } else {
        Err(margin)
    }
}

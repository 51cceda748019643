//! The shape step for polynomial dynamics (docs/certificate.md,
//! "Polynomial dynamics"): the discrete-time counterpart of the paper's
//! eq. 7 with a constant `X` and a polynomial feedback `v = Y(δ) X⁻¹ δ`,
//! `Y(δ) = Σ_β Y_β δ^β` over the monomials of degree ≤ `degree`.
//!
//! With `M(δ) = A(δ) X + B(δ) Y(δ)` (the factorization of
//! `crate::certify::polynomial_loop`), `δ⁺ = M(δ) X⁻¹ δ`, and on a region that contains
//! the set
//!
//! - invariance: `[[λ X, M(δ)ᵀ], [M(δ), X]] ⪰ 0` gives
//!   `δ⁺ᵀX⁻¹δ⁺ ≤ λ δᵀX⁻¹δ`;
//! - inputs (eq. 7f): `[[ρ², cᵀY(δ)], [Y(δ)ᵀc, X]] ⪰ 0` gives
//!   `|cᵀY(δ)X⁻¹δ| ≤ ρ` on the set;
//! - the region `{δᵀRδ ≤ 1}` contains the set: `R⁻¹ − X ⪰ 0`;
//!
//! each polynomial condition as a matrix SOS on the region
//! (`super::sos_matrix`). Containment in the safe set is the same as for
//! matrix dynamics: it depends on `X` alone.

use mpcbf_dsl::{Monomial, Polynomial};
use nalgebra::{DMatrix, DVector};

use super::affine::{AffMat, Affine};
use super::sdp::{Constraint, Program};
use super::sos_matrix::{PolyAff, add_product, psd_on_region};
use crate::certify::sos::basis;

/// The polynomial data of one shape step.
#[derive(Debug, Clone)]
pub struct PolyStep {
    /// `A(δ)`, n×n, row-major.
    pub a: Vec<Vec<Polynomial>>,
    /// `B(δ)`, n×m, row-major.
    pub b: Vec<Vec<Polynomial>>,
    /// `R`: the region `{δᵀRδ ≤ 1}` the conditions hold on.
    pub region: DMatrix<f64>,
    /// The degree of `Y(δ)`; 0 is a linear feedback.
    pub degree: u32,
    /// `λ` of the invariance condition.
    pub contraction: f64,
}

/// The monomials of degree 1 to `degree` in `n` variables: the higher
/// terms of `Y(δ)`.
pub fn higher_monomials(n: usize, degree: u32) -> Vec<Monomial> {
    basis(n, degree)
        .into_iter()
        .filter(|m| m.degree() > 0)
        .collect()
}

/// `Y(δ)` entry `(i, k)` as a polynomial with affine coefficients.
fn y_entry(y0: &AffMat, higher: &[(Monomial, AffMat)], n: usize, i: usize, k: usize) -> PolyAff {
    let mut out = PolyAff::new();
    out.entry(Monomial::one(n))
        .or_default()
        .add_scaled(y0.at(i, k), 1.0);
    for (m, y) in higher {
        out.entry(m.clone())
            .or_default()
            .add_scaled(y.at(i, k), 1.0);
    }
    out
}

fn constant(n: usize, a: &Affine) -> PolyAff {
    let mut out = PolyAff::new();
    out.insert(Monomial::one(n), a.clone());
    out
}

/// Adds the polynomial conditions and returns the variables of `Y`'s
/// higher terms. `room` and `rows` are as for matrix dynamics; an input
/// without room gets `Y_i ≡ 0`.
// Matrix entries are indexed in pairs; iterators would hide the algebra.
#[allow(clippy::needless_range_loop)]
pub fn constrain(
    pr: &mut Program,
    x: &AffMat,
    y0: &AffMat,
    step: &PolyStep,
    room: &[f64],
    rows: &[(DVector<f64>, f64)],
) -> Vec<(Monomial, AffMat)> {
    let n = x.rows;
    let m = y0.rows;
    let higher: Vec<(Monomial, AffMat)> = higher_monomials(n, step.degree)
        .into_iter()
        .map(|mono| (mono, pr.matrix(m, n)))
        .collect();

    // M(δ) = A(δ) X + B(δ) Y(δ).
    let mut mm = vec![vec![PolyAff::new(); n]; n];
    let one = Monomial::one(n);
    for i in 0..n {
        for k in 0..n {
            for j in 0..n {
                add_product(&mut mm[i][k], &step.a[i][j], &one, x.at(j, k));
            }
            for l in 0..m {
                for (ym, ya) in y_entry(y0, &higher, n, l, k) {
                    add_product(&mut mm[i][k], &step.b[i][l], &ym, &ya);
                }
            }
        }
    }
    let mut lmat = vec![vec![PolyAff::new(); 2 * n]; 2 * n];
    for i in 0..n {
        for k in 0..n {
            let mut top = x.at(i, k).clone();
            top.constant *= step.contraction;
            for v in top.terms.values_mut() {
                *v *= step.contraction;
            }
            lmat[i][k] = constant(n, &top);
            lmat[n + i][n + k] = constant(n, x.at(i, k));
            lmat[n + i][k] = mm[i][k].clone();
            lmat[k][n + i] = mm[i][k].clone();
        }
    }
    psd_on_region(pr, &lmat, n, &step.region);

    // The set lies in the region: R⁻¹ − X ⪰ 0.
    if let Some(rinv) = crate::certify::linalg::spd_inverse(&step.region) {
        pr.push(Constraint::Psd(AffMat::constant(&rinv).add(&x.scale(-1.0))));
    }

    // Inputs, when the feedback is polynomial (a linear one keeps the
    // exact LMIs of matrix dynamics).
    if step.degree > 0 {
        let mut limits: Vec<(DVector<f64>, f64)> = (0..m)
            .map(|i| {
                let mut e = DVector::zeros(m);
                e[i] = 1.0;
                (e, room[i])
            })
            .collect();
        limits.extend(rows.iter().cloned());
        for (c, rho) in &limits {
            // cᵀY(δ), a row of polynomials.
            let cy: Vec<PolyAff> = (0..n)
                .map(|k| {
                    let mut out = PolyAff::new();
                    for l in 0..m {
                        if c[l] != 0.0 {
                            for (ym, ya) in y_entry(y0, &higher, n, l, k) {
                                out.entry(ym).or_default().add_scaled(&ya, c[l]);
                            }
                        }
                    }
                    out
                })
                .collect();
            if *rho <= 0.0 {
                pr.push(Constraint::Zero(
                    cy.into_iter().flat_map(|p| p.into_values()).collect(),
                ));
                continue;
            }
            let mut l = vec![vec![PolyAff::new(); n + 1]; n + 1];
            l[0][0] = constant(n, &Affine::constant(rho * rho));
            for k in 0..n {
                l[0][k + 1] = cy[k].clone();
                l[k + 1][0] = cy[k].clone();
                for j in 0..n {
                    l[k + 1][j + 1] = constant(n, x.at(k, j));
                }
            }
            psd_on_region(pr, &l, n, &step.region);
        }
    }
    higher
}

/// The law's terms of degree ≥ 2, `κ₂_i(δ) = Σ_β δ^β (Y_β X⁻¹ δ)_i`, from
/// the solved `Y_β` and `P = X⁻¹`; `None` when there are none.
pub fn higher_law(
    higher: &[(Monomial, DMatrix<f64>)],
    p: &DMatrix<f64>,
    room: &[f64],
) -> Option<Vec<Polynomial>> {
    if higher.is_empty() {
        return None;
    }
    let n = p.nrows();
    let m = room.len();
    let mut out = vec![Polynomial::zero(n); m];
    for (mono, y) in higher {
        let k = y * p;
        for i in 0..m {
            if room[i] == 0.0 {
                continue;
            }
            for j in 0..n {
                out[i].add_term(mono.mul(&Monomial::var(n, j)), k[(i, j)]);
            }
        }
    }
    Some(out)
}

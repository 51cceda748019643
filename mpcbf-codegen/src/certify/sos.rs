//! Sum-of-squares certificates by Gram matrices, shared by synthesis (which
//! finds them) and verification (which checks them in pure Rust): for
//! safe-set polynomials of degree 3 and 4, and, with polynomial dynamics,
//! for invariance and the input bounds of a polynomial local law.
//!
//! Around a center, with `δ = x − x̄` and `h(δ) = 1 − δᵀPδ`, the set
//! `{h ≥ 0}` lies in `{q ≥ 0}` (q the shifted constraint) if
//!
//! `q = s·h + σ`, with `s = ‖L w(δ)‖²` and `σ = z(δ)ᵀ G z(δ)`, `G ⪰ 0`,
//!
//! where `w = (1, δ)` and `z` holds every monomial of degree ≤ 2. On the set
//! `h ≥ 0`, both `s·h` and `σ` are non-negative, so `q ≥ 0`. Storing `s` by
//! its factor `L` makes it a sum of squares exactly, whatever the floats.
//!
//! In general `z` holds the monomials of degree ≤ `d` and `w` those of
//! degree ≤ `d − 1`, with `2d` at least the degree of `q` ([`degree_for`]).
//!
//! Verification ([`proven_margin`]) computes the identity residual
//! `e = q − s·h − zᵀGz` with tracked rounding (`crate::certify::rigor`), so that
//! `ē_α = |ẽ_α| + γ·M_α` bounds every coefficient of the *exact* residual
//! of the stored numbers. Any polynomial `e` of degree ≤ `2d` equals `zᵀEz`
//! for a symmetric `E` whose entries are at most `max|e_α|` (put each
//! coefficient on one pair of Gram entries), so `‖E‖₂ ≤ N·max ē_α`
//! (`N = |z|`). It then proves `G ⪰ (N·max ē_α) I` by a Cholesky whose own
//! rounding is covered ([`crate::certify::rigor::proves_psd_above`]), so `G + E ⪰
//! 0` and `q − s·h` is exactly a sum of squares. This is a proof about the
//! stored numbers, not a tolerance.

use mpcbf_dsl::{Monomial, Polynomial};
use nalgebra::DMatrix;

use crate::certify::linalg::min_eig;
use crate::certify::rigor::{Tracked, gamma, proves_psd_above};

/// Every monomial in `n` variables of degree ≤ `d`, in graded order.
pub fn basis(n: usize, d: u32) -> Vec<Monomial> {
    let mut out = Vec::new();
    fn rec(n: usize, i: usize, left: u32, cur: &mut Vec<u32>, out: &mut Vec<Monomial>) {
        if i == n {
            out.push(Monomial(cur.clone()));
            return;
        }
        for e in 0..=left {
            cur[i] = e;
            rec(n, i + 1, left - e, cur, out);
        }
        cur[i] = 0;
    }
    rec(n, 0, d, &mut vec![0; n], &mut out);
    out.sort();
    out
}

/// `zᵀ G z` as a polynomial.
pub fn gram_poly(z: &[Monomial], g: &DMatrix<f64>) -> Polynomial {
    let n = z.first().map(|m| m.0.len()).unwrap_or(0);
    let mut p = Polynomial::zero(n);
    for i in 0..z.len() {
        for j in 0..z.len() {
            p.add_term(z[i].mul(&z[j]), g[(i, j)]);
        }
    }
    p
}

/// `h(δ) = 1 − δᵀPδ`.
pub fn h_poly(p: &DMatrix<f64>) -> Polynomial {
    let n = p.nrows();
    let mut h = Polynomial::constant(n, 1.0);
    for i in 0..n {
        for j in 0..n {
            h.add_term(Monomial::var(n, i).mul(&Monomial::var(n, j)), -p[(i, j)]);
        }
    }
    h
}

/// The half-degree `d` of the Gram basis for a polynomial of degree
/// `degree` certified on `{h ≥ 0}` with `h` quadratic: `2d ≥ degree`, and
/// at least 1 so the multiplier basis is not empty.
pub fn degree_for(degree: u32) -> u32 {
    degree.div_ceil(2).max(1)
}

/// The margin of a safe-set SOS certificate (`q` of degree 3–4 around the
/// center, `h = 1 − δᵀPδ`); see [`proven_margin`].
pub fn margin(
    q: &Polynomial,
    p: &DMatrix<f64>,
    s_factor: &DMatrix<f64>,
    gram: &DMatrix<f64>,
) -> f64 {
    if q.degree() > 4 {
        return f64::NAN;
    }
    proven_margin(&Tracked::exact(q), p, s_factor, gram, 2, MIN_RELATIVE)
}

/// The relative margin the gate requires, as `crate::certify::verify::MIN_MARGIN`.
const MIN_RELATIVE: f64 = 1e-9;

/// The margin of the certificate `q = ‖L w‖²·h + zᵀGz` of `q ≥ 0` on
/// `{δᵀPδ ≤ 1}` with Gram half-degree `d`: `(λ_min(G) − N·max ē_α)/max|q_α|`
/// when `G ⪰ (N·max ē_α + required·max|q_α|) I` is proven (see the module
/// documentation), and at most 0 otherwise, so a certificate that only the
/// rounded eigenvalues would pass is refused. `q` carries the rounding of
/// its own computation. NaN when the shapes do not match `d`.
pub fn proven_margin(
    q: &Tracked,
    p: &DMatrix<f64>,
    s_factor: &DMatrix<f64>,
    gram: &DMatrix<f64>,
    d: u32,
    required: f64,
) -> f64 {
    let n = q.value.nvars();
    let w = basis(n, d.saturating_sub(1));
    let z = basis(n, d);
    if d == 0
        || p.shape() != (n, n)
        || s_factor.ncols() != w.len()
        || gram.shape() != (z.len(), z.len())
        || q.value.degree() > 2 * d
        || s_factor.iter().chain(gram.iter()).any(|v| !v.is_finite())
    {
        return f64::NAN;
    }
    // s = Σ_r (Σ_i L_ri w_i)²: each inner sum has distinct monomials, so it
    // is exact; the squares and their sum are tracked.
    let mut s = Tracked::constant(n, 0.0);
    for r in 0..s_factor.nrows() {
        let mut lin = Polynomial::zero(n);
        for (i, m) in w.iter().enumerate() {
            lin.add_term(m.clone(), s_factor[(r, i)]);
        }
        let lin = Tracked::exact(&lin);
        s = s.add(&lin.mul(&lin));
    }
    let sh = s.mul(&Tracked::exact(&h_poly(p)));
    // zᵀGz: each coefficient sums at most N² Gram entries.
    let gz = Tracked {
        value: gram_poly(&z, gram),
        magnitude: gram_poly(&z, &gram.abs()),
        depth: (z.len() * z.len()) as u64,
    };
    let e = q.sub(&sh).sub(&gz);
    let bound = gamma(e.depth);
    let max_e = e
        .value
        .terms()
        .map(|(m, c)| (m, c.abs()))
        .chain(e.magnitude.terms().map(|(m, _)| (m, 0.0)))
        .map(|(m, c)| c + bound * e.magnitude.coeff(m))
        .fold(0.0, f64::max);
    let scale = q
        .value
        .terms()
        .map(|(_, c)| c.abs())
        .fold(f64::MIN_POSITIVE, f64::max);
    let tau = z.len() as f64 * max_e;
    let margin = (min_eig(gram) - tau) / scale;
    if proves_psd_above(gram, tau + required * scale) {
        margin
    } else {
        margin.min(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basis_sizes() {
        assert_eq!(basis(2, 2).len(), 6);
        assert_eq!(basis(12, 2).len(), 91);
        assert_eq!(basis(3, 1).len(), 4);
        assert_eq!(basis(2, 2)[0], Monomial(vec![0, 0]));
    }

    /// q = 2 − x⁴ ≥ 0 on the unit disc: q = 1·h + (1 − x⁴ + x² + y²)... the
    /// hand-made certificate q = s·h + σ with s = 1, σ = 1 + x² + y² − x⁴
    /// is not SOS, so a wrong certificate must not verify.
    #[test]
    fn a_wrong_certificate_fails() {
        let x = Polynomial::var(2, 0);
        let q = Polynomial::constant(2, 2.0).sub(&x.pow(4));
        let p = DMatrix::identity(2, 2);
        let l = DMatrix::from_row_slice(1, 3, &[1.0, 0.0, 0.0]);
        let g = DMatrix::identity(6, 6);
        assert!(!(margin(&q, &p, &l, &g) > 0.0));
    }

    /// A certificate with no room is refused even when its identity is
    /// exact: 1 − δ² = 1·h + 0 and 2 − δ² = 1·h + 1 have singular Gram
    /// matrices. 2 = 1·h + (1 + δ²) has G = I, e = 0 and margin 1/2.
    #[test]
    fn proven_margin_needs_room() {
        let x = Polynomial::var(1, 0);
        let p = DMatrix::identity(1, 1);
        let l = DMatrix::from_row_slice(1, 1, &[1.0]);
        let q1 = Polynomial::constant(1, 1.0).sub(&x.mul(&x));
        let g0 = DMatrix::zeros(2, 2);
        assert!(!(proven_margin(&Tracked::exact(&q1), &p, &l, &g0, 1, 1e-9) > 0.0));
        let q2 = Polynomial::constant(1, 2.0).sub(&x.mul(&x));
        let mut g1 = DMatrix::zeros(2, 2);
        g1[(0, 0)] = 1.0;
        assert!(!(proven_margin(&Tracked::exact(&q2), &p, &l, &g1, 1, 1e-9) > 0.0));
        let q3 = Polynomial::constant(1, 2.0);
        let g3 = DMatrix::identity(2, 2);
        let m = proven_margin(&Tracked::exact(&q3), &p, &l, &g3, 1, 1e-9);
        assert!((m - 0.5).abs() < 1e-12, "margin {m}");
    }
}

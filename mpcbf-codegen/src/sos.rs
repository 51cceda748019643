//! Sum-of-squares certificates by Gram matrices, for safe-set polynomials of
//! degree 3 and 4, shared by synthesis (which finds them) and verification
//! (which checks them in pure Rust).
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
//! Verification computes the identity residual `e = q − s·h − zᵀGz` and
//! requires `λ_min(G) > N·max|e_α|` (`N = |z|`): any polynomial `e` of
//! degree ≤ 4 equals `zᵀEz` for some symmetric `E` with every entry at most
//! `max|e_α|`, so `‖E‖₂ ≤ N·max|e_α|` and `G + E ⪰ 0` makes `q − s·h` an
//! exact sum of squares.

use mpcbf_dsl::{Monomial, Polynomial};
use nalgebra::DMatrix;

use crate::synth_linalg::min_eig;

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

/// The verified margin of an SOS certificate: `λ_min(G) − N·max|e_α|`,
/// relative to the size of `q`'s coefficients. Positive means certified.
pub fn margin(
    q: &Polynomial,
    p: &DMatrix<f64>,
    s_factor: &DMatrix<f64>,
    gram: &DMatrix<f64>,
) -> f64 {
    let n = q.nvars();
    let w = basis(n, 1);
    let z = basis(n, 2);
    if s_factor.ncols() != w.len() || gram.shape() != (z.len(), z.len()) || q.degree() > 4 {
        return f64::NAN;
    }
    let s = gram_poly(&w, &(s_factor.transpose() * s_factor));
    let e = q.sub(&s.mul(&h_poly(p))).sub(&gram_poly(&z, gram));
    let max_e = e.terms().map(|(_, c)| c.abs()).fold(0.0, f64::max);
    let scale = q
        .terms()
        .map(|(_, c)| c.abs())
        .fold(f64::MIN_POSITIVE, f64::max);
    (min_eig(gram) - z.len() as f64 * max_e) / scale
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
}

//! Polynomial-matrix SOS conditions for the SDP: `L(δ) ⪰ 0` on a region
//! `{δ : δᵀRδ ≤ 1}`, for a symmetric matrix `L` whose entries are
//! polynomials in `δ` with coefficients affine in the decision variables.
//!
//! With a vector `w` of free variables the condition reads
//! `wᵀL(δ)w − σ(δ, w)·(1 − δᵀRδ) = zᵀGz`, `G ⪰ 0`, with
//! `σ = yᵀSy`, `S ⪰ 0`, `z = w ⊗ (monomials of δ of degree ≤ k)` and
//! `y = w ⊗ (monomials of degree ≤ k − 1)`. On the region `σ·(1 − δᵀRδ)`
//! is non-negative, so `wᵀL(δ)w ≥ 0` there for every `w`. It is linear in
//! the decision variables, coefficient by coefficient.

use std::collections::BTreeMap;

use mpcbf_dsl::{Monomial, Polynomial};
use nalgebra::DMatrix;

use super::affine::{AffMat, Affine};
use super::sdp::{Constraint, Program};
use crate::certify::sos::basis;

/// A polynomial in `δ` with affine coefficients.
pub type PolyAff = BTreeMap<Monomial, Affine>;

/// `c · p` accumulated into `out`, shifted by the monomial `by`.
pub fn add_product(out: &mut PolyAff, p: &Polynomial, by: &Monomial, coeff: &Affine) {
    for (m, c) in p.terms() {
        out.entry(m.mul(by)).or_default().add_scaled(coeff, c);
    }
}

/// The largest degree in `δ` of any entry.
fn degree(l: &[Vec<PolyAff>]) -> u32 {
    l.iter()
        .flatten()
        .flat_map(|p| {
            p.iter()
                .filter(|(_, a)| !is_zero(a))
                .map(|(m, _)| m.degree())
        })
        .max()
        .unwrap_or(0)
}

fn is_zero(a: &Affine) -> bool {
    a.constant == 0.0 && a.terms.values().all(|v| *v == 0.0)
}

/// Imposes `L(δ) ⪰ 0` on `{δᵀRδ ≤ 1}`. A constant `L` becomes a plain
/// LMI. `n` is the number of variables of `δ`.
// Matrix entries are indexed in pairs; iterators would hide the algebra.
#[allow(clippy::needless_range_loop)]
pub fn psd_on_region(pr: &mut Program, l: &[Vec<PolyAff>], n: usize, region: &DMatrix<f64>) {
    let p = l.len();
    let d = degree(l);
    if d == 0 {
        let mut m = AffMat::zeros(p, p);
        for a in 0..p {
            for b in 0..p {
                if let Some(v) = l[a][b].get(&Monomial::one(n)) {
                    *m.at_mut(a, b) = v.clone();
                }
            }
        }
        pr.push(Constraint::Psd(m));
        return;
    }
    let k = d.div_ceil(2);
    // Monomials in (δ, w): δ exponents first, then w's.
    let joint = |delta: &Monomial, a: usize, b: usize| -> Monomial {
        let mut e = delta.0.clone();
        e.extend(std::iter::repeat_n(0, p));
        e[n + a] += 1;
        e[n + b] += 1;
        Monomial(e)
    };
    let zb = basis(n, k);
    let yb = basis(n, k - 1);
    let z: Vec<(usize, &Monomial)> = (0..p)
        .flat_map(|a| zb.iter().map(move |m| (a, m)))
        .collect();
    let y: Vec<(usize, &Monomial)> = (0..p)
        .flat_map(|a| yb.iter().map(move |m| (a, m)))
        .collect();
    let g = pr.symmetric(z.len());
    let s = pr.symmetric(y.len());
    let mut coeff: BTreeMap<Monomial, Affine> = BTreeMap::new();
    for a in 0..p {
        for b in 0..p {
            for (m, v) in &l[a][b] {
                coeff.entry(joint(m, a, b)).or_default().add_scaled(v, 1.0);
            }
        }
    }
    // r(δ) = 1 − δᵀRδ.
    let mut r = Polynomial::constant(n, 1.0);
    for i in 0..n {
        for j in 0..n {
            r.add_term(
                Monomial::var(n, i).mul(&Monomial::var(n, j)),
                -region[(i, j)],
            );
        }
    }
    for (i, (a, mi)) in y.iter().enumerate() {
        for (j, (b, mj)) in y.iter().enumerate() {
            let base = mi.mul(mj);
            for (m, c) in r.terms() {
                coeff
                    .entry(joint(&m.mul(&base), *a, *b))
                    .or_default()
                    .add_scaled(s.at(i, j), -c);
            }
        }
    }
    for (i, (a, mi)) in z.iter().enumerate() {
        for (j, (b, mj)) in z.iter().enumerate() {
            coeff
                .entry(joint(&mi.mul(mj), *a, *b))
                .or_default()
                .add_scaled(g.at(i, j), -1.0);
        }
    }
    pr.push(Constraint::Zero(coeff.into_values().collect()));
    pr.push(Constraint::Psd(g));
    pr.push(Constraint::Psd(s));
}

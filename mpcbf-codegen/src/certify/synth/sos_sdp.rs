//! Finding SOS certificates (see `crate::certify::sos`) with the SDP solver: for a
//! fixed ellipsoid `P`, the multiplier Gram `S ⪰ 0` and the remainder Gram
//! `G ⪰ t·I` that satisfy `q = (wᵀSw)·h + zᵀGz` coefficient by coefficient,
//! maximizing `t`.

use std::collections::BTreeMap;

use mpcbf_dsl::{Monomial, Polynomial};
use nalgebra::DMatrix;

use super::affine::Affine;
use super::sdp::{Constraint, Outcome, Program};
use crate::certify::sos::{basis, h_poly};

/// The certificate `(L, G)` of a safe-set polynomial of degree 3–4 and its
/// solver margin `t`, or `None` when the solver finds none with `t > 0`.
pub fn certificate(q: &Polynomial, p: &DMatrix<f64>) -> Option<(DMatrix<f64>, DMatrix<f64>, f64)> {
    certificate_of_degree(q, p, 2)
}

/// The certificate `q = ‖L w‖²·h + zᵀGz` with Gram half-degree `d`
/// (`z` of degree ≤ `d`, `w` of degree ≤ `d − 1`), maximizing the smallest
/// eigenvalue `t` of `G`.
pub fn certificate_of_degree(
    q: &Polynomial,
    p: &DMatrix<f64>,
    d: u32,
) -> Option<(DMatrix<f64>, DMatrix<f64>, f64)> {
    let n = q.nvars();
    let scale = q.terms().map(|(_, c)| c.abs()).fold(0.0, f64::max);
    if !(scale > 0.0) {
        return None;
    }
    let qn = q.scale(1.0 / scale);
    let w = basis(n, d.saturating_sub(1));
    let z = basis(n, d);
    let h = h_poly(p);
    let mut pr = Program::default();
    let s = pr.symmetric(w.len());
    let g = pr.symmetric(z.len());
    let t = pr.scalar();
    let mut coeff: BTreeMap<Monomial, Affine> = BTreeMap::new();
    for (m, c) in qn.terms() {
        coeff.entry(m.clone()).or_default().constant += c;
    }
    for i in 0..w.len() {
        for j in 0..w.len() {
            let wij = Polynomial::constant(n, 1.0).mul(&mono(&w[i].mul(&w[j])));
            for (m, c) in wij.mul(&h).terms() {
                coeff
                    .entry(m.clone())
                    .or_default()
                    .add_scaled(s.at(i, j), -c);
            }
        }
    }
    for i in 0..z.len() {
        for j in 0..z.len() {
            coeff
                .entry(z[i].mul(&z[j]))
                .or_default()
                .add_scaled(g.at(i, j), -1.0);
        }
    }
    pr.push(Constraint::Zero(coeff.into_values().collect()));
    pr.push(Constraint::Psd(s.clone()));
    let mut shifted = g.clone();
    for i in 0..z.len() {
        shifted.at_mut(i, i).add_scaled(&Affine::var(t), -1.0);
    }
    pr.push(Constraint::Psd(shifted));
    // t ≤ 1 keeps the program bounded; q is normalized, so 1 is generous.
    let mut cap = Affine::constant(1.0);
    cap.add_scaled(&Affine::var(t), -1.0);
    pr.push(Constraint::Nonneg(vec![cap]));
    pr.objective = vec![(t, -1.0)];
    let Outcome::Solved(v) = pr.solve() else {
        return None;
    };
    if !(v[t] > 0.0) {
        return None;
    }
    let sm = s.eval(&v) * scale;
    let gm = g.eval(&v) * scale;
    Some((factor(&sm), (&gm + gm.transpose()) * 0.5, v[t]))
}

fn mono(m: &Monomial) -> Polynomial {
    let mut p = Polynomial::zero(m.0.len());
    p.add_term(m.clone(), 1.0);
    p
}

/// `L` with `LᵀL = S⁺`, the positive part of `S`: the multiplier is then a
/// sum of squares by construction, whatever rounding did to `S`.
fn factor(s: &DMatrix<f64>) -> DMatrix<f64> {
    let k = s.nrows();
    match nalgebra::SymmetricEigen::try_new((s + s.transpose()) * 0.5, f64::EPSILON, 10_000) {
        Some(e) => {
            let mut l = DMatrix::zeros(k, k);
            for r in 0..k {
                let lam = e.eigenvalues[r].max(0.0).sqrt();
                for c in 0..k {
                    l[(r, c)] = lam * e.eigenvectors[(c, r)];
                }
            }
            l
        }
        None => DMatrix::zeros(k, k),
    }
}

/// The largest ball radius around the center for which a certificate
/// exists, by bisection (at most 40 SDPs).
pub fn inner_radius(q: &Polynomial) -> f64 {
    let n = q.nvars();
    let fits = |r: f64| certificate(q, &(DMatrix::identity(n, n) / (r * r))).is_some();
    let (mut lo, mut hi) = (0.0, 1.0);
    let mut steps = 0;
    while fits(hi) && hi < 1e6 && steps < 20 {
        lo = hi;
        hi *= 2.0;
        steps += 1;
    }
    for _ in 0..20 {
        let mid = (lo + hi) / 2.0;
        if fits(mid) { lo = mid } else { hi = mid }
    }
    lo
}

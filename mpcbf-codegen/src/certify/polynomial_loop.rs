//! Polynomial dynamics around a fixed point: the deviation map under a
//! polynomial local law, the polynomials whose SOS certificates prove
//! invariance and the input bounds, and the linear-like factorization that
//! synthesis writes its matrix conditions with. Shared by synthesis and
//! verification, so both speak about the same polynomials.
//!
//! With `δ = x − x̄` and the law `u = ū + κ(δ)`, `κ(δ) = Kδ + κ₂(δ)` (`κ₂`
//! of degree ≥ 2, absent for a linear law), the discrete-time map gives
//!
//! `δ⁺(δ) = f_d(x̄ + δ) + g_d(x̄ + δ)(ū + κ(δ)) − x̄`,
//!
//! and the set `{δᵀPδ ≤ 1}` is invariant when `q(δ) = 1 − δ⁺ᵀPδ⁺ ≥ 0`
//! on it. Everything here is computed with tracked rounding
//! (`crate::certify::rigor`) from the stored numbers.

use mpcbf_dsl::problem::ControlAffine;
use mpcbf_dsl::{Monomial, Polynomial, Problem};
use nalgebra::DMatrix;

use crate::certify::rigor::Tracked;

/// `κ_i(δ) = K_i δ + κ₂_i(δ)` per input. Exact: the linear and higher
/// terms have distinct monomials.
pub fn law(k: &DMatrix<f64>, higher: Option<&[Polynomial]>) -> Vec<Polynomial> {
    let n = k.ncols();
    (0..k.nrows())
        .map(|i| {
            let mut p = higher
                .and_then(|h| h.get(i).cloned())
                .unwrap_or_else(|| Polynomial::zero(n));
            for j in 0..n {
                p.add_term(Monomial::var(n, j), k[(i, j)]);
            }
            p
        })
        .collect()
}

/// `δ⁺(δ)` per state, tracked.
pub fn deviation_map(
    map: &ControlAffine,
    center: &[f64],
    input: &[f64],
    law: &[Polynomial],
) -> Vec<Tracked> {
    let n = center.len();
    map.drift
        .iter()
        .zip(&map.input)
        .enumerate()
        .map(|(i, (f, g))| {
            let mut row = Tracked::shifted(f, center);
            for (j, gij) in g.iter().enumerate() {
                let u = Tracked::exact(&law[j]).add(&Tracked::constant(n, input[j]));
                row = row.add(&Tracked::shifted(gij, center).mul(&u));
            }
            row.sub(&Tracked::constant(n, center[i]))
        })
        .collect()
}

/// `V(δ⁺) = δ⁺ᵀ P δ⁺`, with tracked rounding.
pub fn value_polynomial(next: &[Tracked], p: &DMatrix<f64>) -> Tracked {
    let n = p.nrows();
    let mut v = Tracked::constant(n, 0.0);
    for i in 0..n {
        for j in 0..n {
            if p[(i, j)] != 0.0 {
                v = v.add(&next[i].mul(&next[j]).scale(p[(i, j)]));
            }
        }
    }
    v
}

/// `q(δ) = ρ² − δ⁺ᵀ P δ⁺`: on the set, the step lands in the set shrunk to
/// `‖δ⁺‖_P ≤ ρ` (a robust set's invariance, docs/robust.md).
pub fn level_polynomial(next: &[Tracked], p: &DMatrix<f64>, level: f64) -> Tracked {
    Tracked::constant(p.nrows(), level).sub(&value_polynomial(next, p))
}

/// The polynomials that must be non-negative on the set for the law to
/// respect the input constraints: per input bound, `κ_i(δ) + ū_i − lo_i`
/// and `hi_i − ū_i − κ_i(δ)`; then per polytopic row `a·u ≤ b`,
/// `b − a·ū − a·κ(δ)`. Only needed for a law with terms of degree ≥ 2
/// (a linear law has a closed-form check).
pub fn input_polynomials(problem: &Problem, law: &[Polynomial], input: &[f64]) -> Vec<Tracked> {
    let n = law.first().map_or(0, Polynomial::nvars);
    let mut out = Vec::with_capacity(2 * problem.m() + problem.input_rows.len());
    for (i, b) in problem.input_bounds.iter().enumerate() {
        let k = Tracked::exact(&law[i]);
        let below = Tracked::constant(n, input[i]).sub(&Tracked::constant(n, b.lower));
        let above = Tracked::constant(n, b.upper).sub(&Tracked::constant(n, input[i]));
        out.push(k.add(&below));
        out.push(above.sub(&k));
    }
    for row in &problem.input_rows {
        let mut au = Tracked::constant(n, 0.0);
        let mut ak = Tracked::constant(n, 0.0);
        for (j, aj) in row.coeffs.iter().enumerate() {
            // `a_j ū_j` is a rounded product: tracked like every other.
            au = au.add(&Tracked::constant(n, input[j]).scale(*aj));
            ak = ak.add(&Tracked::exact(&law[j]).scale(*aj));
        }
        out.push(Tracked::constant(n, row.upper).sub(&au).sub(&ak));
    }
    out
}

/// The linear-like form `δ⁺ = r + A(δ)δ + B(δ)v` of the map around
/// `(x̄, ū)` (paper eq. 5, discrete time): `B(δ) = g_d(x̄ + δ)`, and
/// `A(δ)δ = f_d(x̄ + δ) − f_d(x̄) + (g_d(x̄ + δ) − g_d(x̄))ū` with each term
/// `c·δ^α` put in the column of the first variable that divides it. The
/// factorization is not unique; this one is deterministic. Returns
/// `(A(δ), B(δ))` row-major; `r` (the equilibrium residual) is left to
/// verification, which sees the exact map.
pub fn factorization(
    map: &ControlAffine,
    center: &[f64],
    input: &[f64],
) -> (Vec<Vec<Polynomial>>, Vec<Vec<Polynomial>>) {
    let n = center.len();
    let mut a = vec![vec![Polynomial::zero(n); n]; n];
    let mut b = Vec::with_capacity(n);
    for (i, (f, g)) in map.drift.iter().zip(&map.input).enumerate() {
        let mut phi = f.shift(center);
        let mut brow = Vec::with_capacity(g.len());
        for (j, gij) in g.iter().enumerate() {
            let shifted = gij.shift(center);
            phi = phi.add(&shifted.scale(input[j]));
            brow.push(shifted);
        }
        for (m, c) in phi.terms() {
            let Some(col) = m.0.iter().position(|e| *e > 0) else {
                continue;
            };
            let mut rest = m.clone();
            rest.0[col] -= 1;
            a[i][col].add_term(rest, c);
        }
        b.push(brow);
    }
    (a, b)
}

/// The Jacobians `∂f_d/∂x` and `g_d` at `(x̄, ū)`: the linearization the
/// linear synthesis and the stabilizability test see.
pub fn linearization(
    map: &ControlAffine,
    center: &[f64],
    input: &[f64],
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = center.len();
    let m = input.len();
    let a = DMatrix::from_fn(n, n, |i, j| {
        map.drift[i].derivative(j).eval(center)
            + (0..m)
                .map(|l| map.input[i][l].derivative(j).eval(center) * input[l])
                .sum::<f64>()
    });
    let b = DMatrix::from_fn(n, m, |i, l| map.input[i][l].eval(center));
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// x⁺ = x + 0.1·(x² + u) around x̄ = 1, ū = −1: A(δ) = 1 + 0.2 + 0.1δ,
    /// B = 0.1, and A(δ)δ + B v reproduces the map exactly.
    #[test]
    fn factorization_reproduces_the_map() {
        let x = Polynomial::var(1, 0);
        let map = ControlAffine {
            drift: vec![x.add(&x.mul(&x).scale(0.1))],
            input: vec![vec![Polynomial::constant(1, 0.1)]],
        };
        let (a, b) = factorization(&map, &[1.0], &[-1.0]);
        for d in [-0.7, 0.0, 0.3, 2.0] {
            for v in [-1.0, 0.5] {
                let exact = map.eval(&[1.0 + d], &[-1.0 + v])[0] - 1.0;
                let form = a[0][0].eval(&[d]) * d + b[0][0].eval(&[d]) * v;
                assert!((exact - form).abs() < 1e-14, "δ = {d}, v = {v}");
            }
        }
        let (aj, bj) = linearization(&map, &[1.0], &[-1.0]);
        assert!((aj[(0, 0)] - 1.2).abs() < 1e-15 && (bj[(0, 0)] - 0.1).abs() < 1e-15);
    }
}

//! Rounding made part of the proof: polynomials that carry a bound on
//! their own floating-point error, and a positive-semidefiniteness test
//! that holds for the exact matrix, not for its rounded eigenvalues.
//!
//! **Tracked polynomials.** Every coefficient computed in f64 through
//! additions and multiplications differs from the exact result by at most
//! `γ_k · M`, where `M` is the same computation carried out on the absolute
//! values of every input (subtractions becoming additions), `k` is the
//! longest chain of roundings any coefficient went through, and
//! `γ_k = k u / (1 − k u)` with the unit roundoff `u = 2⁻⁵³` (Higham,
//! *Accuracy and Stability of Numerical Algorithms*, §3.1 and Lemma 3.3).
//! [`Tracked`] computes the value, `M` and `k` side by side, so a
//! verifier can bound the distance from what it computed to the exact
//! polynomial of the certificate's stored numbers.
//!
//! **PSD proofs.** If floating-point Cholesky runs to completion on a
//! symmetric floating-point matrix `Ã` of order `n`, then `Ã + ΔA = R̃ᵀR̃`
//! with `|ΔA| ≤ γ_{n+1} |R̃ᵀ||R̃|` (Demmel), and the diagonal gives
//! `‖r̃_i‖² ≤ ã_ii / (1 − γ_{n+1})`, so `λ_min(Ã) ≥ −γ_{n+1}/(1 − γ_{n+1})
//! · tr(Ã)` (Rump, "Verification of positive definiteness", BIT 2006).
//! [`proves_psd_above`] runs Cholesky on `G − (τ + c) I`, with `c` that
//! bound plus the rounding of the shift itself; success proves
//! `G ⪰ τ I` for the exact `G`.

use mpcbf_dsl::Polynomial;
use nalgebra::DMatrix;

/// The unit roundoff of f64.
pub const UNIT_ROUNDOFF: f64 = f64::EPSILON / 2.0;

/// `γ_k = k u / (1 − k u)`; infinite when `k u ≥ 1/2`, where the bound
/// no longer means anything.
pub fn gamma(k: u64) -> f64 {
    let ku = k as f64 * UNIT_ROUNDOFF;
    if ku >= 0.5 {
        f64::INFINITY
    } else {
        ku / (1.0 - ku)
    }
}

/// A polynomial computed in f64 with the magnitude polynomial and the
/// rounding depth that bound its error.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracked {
    /// The computed coefficients.
    pub value: Polynomial,
    /// The same computation on absolute values: every coefficient of
    /// `value` is within `γ_depth · magnitude` of the exact one.
    pub magnitude: Polynomial,
    /// The longest chain of roundings behind any coefficient.
    pub depth: u64,
}

impl Tracked {
    /// An exact polynomial: stored numbers, no rounding yet.
    pub fn exact(p: &Polynomial) -> Tracked {
        Tracked {
            value: p.clone(),
            magnitude: abs(p),
            depth: 0,
        }
    }

    /// The exact constant `c`.
    pub fn constant(nvars: usize, c: f64) -> Tracked {
        Tracked::exact(&Polynomial::constant(nvars, c))
    }

    /// The exact variable `x_i`.
    pub fn var(nvars: usize, i: usize) -> Tracked {
        Tracked::exact(&Polynomial::var(nvars, i))
    }

    /// `self + other`: one more rounding per coefficient.
    pub fn add(&self, other: &Tracked) -> Tracked {
        Tracked {
            value: self.value.add(&other.value),
            magnitude: self.magnitude.add(&other.magnitude),
            depth: self.depth.max(other.depth) + 1,
        }
    }

    /// `self − other`.
    pub fn sub(&self, other: &Tracked) -> Tracked {
        Tracked {
            value: self.value.sub(&other.value),
            magnitude: self.magnitude.add(&other.magnitude),
            depth: self.depth.max(other.depth) + 1,
        }
    }

    /// `c · self` for an exact `c`.
    pub fn scale(&self, c: f64) -> Tracked {
        Tracked {
            value: self.value.scale(c),
            magnitude: self.magnitude.scale(c.abs()),
            depth: self.depth + 1,
        }
    }

    /// `self · other`: each coefficient is a sum of at most
    /// `min(terms)` products, accumulated one after another.
    pub fn mul(&self, other: &Tracked) -> Tracked {
        let summands = self.value.term_count().min(other.value.term_count()) as u64;
        Tracked {
            value: self.value.mul(&other.value),
            magnitude: self.magnitude.mul(&other.magnitude),
            depth: self.depth.max(other.depth) + summands + 1,
        }
    }

    /// `p(x̄ + δ)` for an exact `p` and exact `x̄`, expanded with tracked
    /// arithmetic.
    pub fn shifted(p: &Polynomial, center: &[f64]) -> Tracked {
        let n = p.nvars();
        let lin: Vec<Tracked> = (0..n)
            .map(|i| Tracked::var(n, i).add(&Tracked::constant(n, center[i])))
            .collect();
        let mut out = Tracked::constant(n, 0.0);
        for (m, c) in p.terms() {
            let mut t = Tracked::constant(n, c);
            for (i, &e) in m.0.iter().enumerate() {
                for _ in 0..e {
                    t = t.mul(&lin[i]);
                }
            }
            out = out.add(&t);
        }
        out
    }

    // Only its tests call it.
    #[cfg(test)]
    /// A bound on `|computed − exact|` for the coefficient of `m`.
    pub fn error_bound(&self, m: &mpcbf_dsl::Monomial) -> f64 {
        gamma(self.depth) * self.magnitude.coeff(m)
    }
}

/// The polynomial with every coefficient replaced by its absolute value.
pub fn abs(p: &Polynomial) -> Polynomial {
    let mut out = Polynomial::zero(p.nvars());
    for (m, c) in p.terms() {
        out.add_term(m.clone(), c.abs());
    }
    out
}

/// Whether `g ⪰ τ I` is proven for the exact symmetric `g`: `g` must be
/// exactly symmetric and finite, and Cholesky must succeed on
/// `g − (τ + c) I` with `c` covering the rounding of Cholesky and of the
/// shift (see the module documentation).
pub fn proves_psd_above(g: &DMatrix<f64>, tau: f64) -> bool {
    let n = g.nrows();
    if g.ncols() != n || !tau.is_finite() || g.iter().any(|v| !v.is_finite()) {
        return false;
    }
    if (0..n).any(|i| (0..i).any(|j| g[(i, j)] != g[(j, i)])) {
        return false;
    }
    if n == 0 {
        return true;
    }
    let diag_abs: f64 = (0..n).map(|i| g[(i, i)].abs()).sum();
    let diag_max = (0..n).map(|i| g[(i, i)].abs()).fold(0.0, f64::max);
    let g1 = gamma(n as u64 + 1);
    // tr(Ã) ≤ Σ|g_ii| + n·|shift|; the shift is at most |τ| + this c, so
    // doubling the Cholesky term covers it while c stays tiny.
    let cholesky = 2.0 * g1 / (1.0 - g1) * (diag_abs + n as f64 * tau.abs());
    let shift_rounding = 2.0 * UNIT_ROUNDOFF * (diag_max + tau.abs());
    let c = cholesky + shift_rounding + f64::MIN_POSITIVE * n as f64;
    let shift = tau + c;
    let mut a = g.clone();
    for i in 0..n {
        a[(i, i)] -= shift;
    }
    nalgebra::Cholesky::new(a).is_some()
}

/// Upper bounds of the diagonal of `P⁻¹` for the exact `P`, from an
/// approximate inverse `X̃`: with `E = I − P X̃` and `‖E‖_∞ < 1`,
/// `P⁻¹ − X̃ = X̃ E (I − E)⁻¹`, so every entry of `P⁻¹` is within
/// `‖X̃‖_∞ ‖E‖_∞ / (1 − ‖E‖_∞)` of `X̃`'s. `‖E‖_∞` is bounded from the f64
/// residual plus `γ_{n+1}(I + |P||X̃|)`, its rounding, and every bound is
/// rounded up. `None` when the residual does not prove `‖E‖_∞ < 1/2` (an
/// inverse too poor to say anything, or a `P` too ill-conditioned for f64).
pub fn inverse_diagonal_bound(p: &DMatrix<f64>, x: &DMatrix<f64>) -> Option<Vec<f64>> {
    let n = p.nrows();
    if p.ncols() != n || x.shape() != (n, n) || p.iter().chain(x.iter()).any(|v| !v.is_finite()) {
        return None;
    }
    let up = crate::certify::interval::up;
    let g = gamma(n as u64 + 2);
    let residual = DMatrix::identity(n, n) - p * x;
    let magnitude = p.abs() * x.abs();
    // Row sums of |Ẽ| + γ (I + |P||X̃|), each term rounded up.
    let e_norm = (0..n)
        .map(|i| {
            (0..n).fold(0.0, |acc, j| {
                let identity = if i == j { 1.0 } else { 0.0 };
                let rounding = up(g * up(identity + up(magnitude[(i, j)] * (1.0 + g))));
                up(acc + up(residual[(i, j)].abs() + rounding))
            })
        })
        .fold(0.0, f64::max);
    if !(e_norm < 0.5) {
        return None;
    }
    let x_norm = (0..n)
        .map(|i| (0..n).fold(0.0, |acc, j| up(acc + x[(i, j)].abs())))
        .fold(0.0, f64::max);
    // ‖X̃‖ ‖E‖ / (1 − ‖E‖), with the division's denominator rounded down.
    let spread = up(up(x_norm * e_norm) / crate::certify::interval::down(1.0 - e_norm));
    Some((0..n).map(|i| up(x[(i, i)] + spread)).collect())
}

/// The next float above a nonnegative `x`, and 0 for 0: a table entry the
/// tube leaves untouched (a zero gain, an undisturbed state) stays exactly
/// zero, as a room of exactly 0 needs.
pub fn up0(x: f64) -> f64 {
    if x == 0.0 {
        0.0
    } else {
        crate::certify::interval::up(x)
    }
}

/// An upper bound of the exact value of a sum of nonnegative products that
/// went through at most `depth` roundings and came out as `v`:
/// `v ≥ (1 − γ) exact` gives `exact ≤ v (1 + 2γ)`, and the product is
/// rounded up once more. A computed 0 is exact only without underflow,
/// which the caller rules out (`linear_tube`'s products bound an underflowed
/// one by the least normal float).
pub fn outward(v: f64, depth: usize) -> f64 {
    up0(v * (1.0 + 2.0 * gamma(depth as u64 + 1)))
}

/// An upper bound of `‖A x + B u + c − x‖_P` for the exact residual of
/// the stored numbers at `(x, u)`: with `|r − r̃| ≤ ε` (`γ_{n+m+2}` of the
/// magnitudes `|A||x| + |B||u| + |c| + |x|`), every `v` in `r̃ ± ε` has
/// `vᵀPv ≤ bᵀ|P|b`, `b = |r̃| + ε`. Returns `√(bᵀ|P|b)`, rounded up; `None`
/// if it is not finite.
pub fn residual_bound(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &[f64],
    x: &[f64],
    u: &[f64],
    p: &DMatrix<f64>,
) -> Option<f64> {
    let up = crate::certify::interval::up;
    let (n, nu) = (a.nrows(), b.ncols());
    let g = gamma((n + nu + 2) as u64);
    let (x, u, c) = (
        nalgebra::DVector::from_column_slice(x),
        nalgebra::DVector::from_column_slice(u),
        nalgebra::DVector::from_column_slice(c),
    );
    let r = a * &x + b * &u + &c - &x;
    let magnitude = a.abs() * x.abs() + b.abs() * u.abs() + c.abs() + x.abs();
    let bound = nalgebra::DVector::from_fn(n, |i, _| {
        up(r[i].abs() + outward(2.0 * g * magnitude[i], n + nu + 2))
    });
    let q = outward((bound.transpose() * p.abs() * &bound)[(0, 0)], 2 * n);
    q.is_finite()
        .then(|| up(q.sqrt() * (1.0 + 2.0 * UNIT_ROUNDOFF)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tracked error bound covers the true rounding of a computation
    /// whose exact result is known: (1/3 + x)³ expanded in floats.
    #[test]
    fn tracked_bound_covers_rounding() {
        let n = 1;
        let third = 1.0 / 3.0;
        let p = Polynomial::var(n, 0).pow(3);
        let t = Tracked::shifted(&p, &[third]);
        // Exact coefficients of (a + x)³ with a the float 1/3: a³, 3a², 3a, 1,
        // computed here in f64 with their own (much smaller) rounding.
        let exact = [third * third * third, 3.0 * third * third, 3.0 * third, 1.0];
        for (k, e) in exact.iter().enumerate() {
            let m = mpcbf_dsl::Monomial(vec![k as u32]);
            let err = (t.value.coeff(&m) - e).abs();
            assert!(
                err <= t.error_bound(&m) + 4.0 * UNIT_ROUNDOFF * e.abs(),
                "coefficient {k}"
            );
        }
    }

    /// `diag(1, 1e-3)` is proven above 0.9e-3 but not above 1.1e-3; a
    /// matrix with a negative eigenvalue of −1e-12 is not proven PSD.
    #[test]
    fn psd_proof_is_tight_and_sound() {
        let g = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 1e-3]));
        assert!(proves_psd_above(&g, 0.9e-3));
        assert!(!proves_psd_above(&g, 1.1e-3));
        let v = nalgebra::DVector::from_vec(vec![1.0, -1.0]) / 2f64.sqrt();
        let bad = DMatrix::identity(2, 2) - &v * v.transpose() * (1.0 + 1e-12);
        assert!(!proves_psd_above(&bad, 0.0));
        // A matrix that is not exactly symmetric proves nothing, however
        // definite its symmetric part.
        let asym = DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.1 + 1e-16, 1.0]);
        assert_ne!(asym[(0, 1)], asym[(1, 0)]);
        assert!(!proves_psd_above(&asym, 0.0));
    }
}

#[cfg(test)]
mod inverse_tests {
    use super::*;
    use num_rational::BigRational;

    /// `(P⁻¹)_00` of a symmetric 2×2 `P`, exactly: `p11 / (p00 p11 − p01²)`.
    fn exact_corner(p: &DMatrix<f64>) -> BigRational {
        let q = |v: f64| BigRational::from_float(v).unwrap();
        let det = q(p[(0, 0)]) * q(p[(1, 1)]) - q(p[(0, 1)]) * q(p[(0, 1)]);
        q(p[(1, 1)]) / det
    }

    /// Ill-conditioned sets (cond(P) from 10⁷ to 10¹²): the 1e-9 relative
    /// widening of the float inverse the Lipschitz box used to take falls
    /// below the exact `(P⁻¹)_00` for some of them, the enclosure never.
    #[test]
    fn the_inverse_diagonal_bound_holds_where_a_relative_widening_does_not() {
        let mut short = 0;
        let mut proven = 0;
        for k in 0..200 {
            let eps = 10f64.powf(-7.0 - 5.0 * k as f64 / 200.0);
            let scale = 1.0 + 0.37 * k as f64;
            let off = (1.0 - eps) * scale * 1.3;
            let p = DMatrix::from_row_slice(2, 2, &[scale * 1.69, off, off, scale]);
            let Some(x) = p.clone().cholesky().map(|c| c.inverse()) else {
                continue;
            };
            let exact = exact_corner(&p);
            let widened = x[(0, 0)].max(0.0).sqrt() * (1.0 + 1e-9);
            if BigRational::from_float(widened * widened).unwrap() < exact {
                short += 1;
            }
            if let Some(d) = inverse_diagonal_bound(&p, &x) {
                proven += 1;
                assert!(
                    BigRational::from_float(d[0]).unwrap() >= exact,
                    "eps = {eps:e}: the bound {} is below the exact corner",
                    d[0]
                );
            }
        }
        assert!(short > 0, "no case showed the old widening short");
        // Up to cond ≈ 10¹² the residual proves the bound every time.
        assert!(proven >= 190, "only {proven} of 200 enclosures succeeded");
        eprintln!("the 1e-9 widening fell short on {short} of 200 sets");
    }

    /// A matrix too ill-conditioned for f64 gets no bound, not a wrong one.
    #[test]
    fn a_singular_matrix_gets_no_bound() {
        let p = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        let x = DMatrix::from_row_slice(2, 2, &[1e16, -1e16, -1e16, 1e16]);
        assert_eq!(inverse_diagonal_bound(&p, &x), None);
    }
}

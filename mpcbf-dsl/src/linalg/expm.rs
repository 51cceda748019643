//! The matrix exponential by scaling and squaring with a Padé approximant
//! (Higham, "The scaling and squaring method for the matrix exponential
//! revisited", SIAM J. Matrix Anal. Appl. 26(4), 2005, Algorithm 2.3).
//!
//! Written here instead of taking nalgebra's `Matrix::exp` because the
//! certificate must come out the same on every CPU: nalgebra's exponential
//! needs its `std` feature, and that feature routes every product of
//! matrices larger than 5×5 through `matrixmultiply`, which picks its
//! kernel (FMA or not, AVX-512 or not) by the CPU it runs on. These
//! products are nalgebra's plain loops, in one order on every machine.

use nalgebra::DMatrix;

/// The degrees of the diagonal Padé approximants tried, with the largest
/// 1-norm `θ_m` for which each meets double precision (Higham's Table 2.3).
const THETA: [(usize, f64); 4] = [
    (3, 1.495585217958292e-2),
    (5, 2.53939833006323e-1),
    (7, 9.504178996162932e-1),
    (9, 2.097847961257068e0),
];

/// `θ_13`: the norm the degree-13 approximant handles after scaling.
const THETA_13: f64 = 5.371920351148152;

/// The coefficients `b_0, …, b_m` of the `[m/m]` Padé approximant of `eˣ`.
fn coefficients(m: usize) -> &'static [f64] {
    match m {
        3 => &[120.0, 60.0, 12.0, 1.0],
        5 => &[30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0],
        7 => &[
            17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0,
        ],
        9 => &[
            17643225600.0,
            8821612800.0,
            2075673600.0,
            302702400.0,
            30270240.0,
            2162160.0,
            110880.0,
            3960.0,
            90.0,
            1.0,
        ],
        _ => &[
            64764752532480000.0,
            32382376266240000.0,
            7771770303897600.0,
            1187353796428800.0,
            129060195264000.0,
            10559470521600.0,
            670442572800.0,
            33522128640.0,
            1323241920.0,
            40840800.0,
            960960.0,
            16380.0,
            182.0,
            1.0,
        ],
    }
}

/// The 1-norm (largest absolute column sum).
fn norm1(a: &DMatrix<f64>) -> f64 {
    a.column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// `e^A` of a square matrix, or `None` when the Padé denominator is
/// singular or the result is not finite.
pub fn expm(a: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    if !a.is_square() || a.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let eye = DMatrix::<f64>::identity(n, n);
    let norm = norm1(a);
    let a2 = a * a;
    for &(m, theta) in &THETA {
        if norm <= theta {
            let b = coefficients(m);
            // U = A Σ b_{2k+1} A^{2k}, V = Σ b_{2k} A^{2k}.
            let mut power = eye.clone();
            let mut odd = &eye * b[1];
            let mut even = &eye * b[0];
            for k in 1..=m / 2 {
                power = &power * &a2;
                odd += &power * b[2 * k + 1];
                even += &power * b[2 * k];
            }
            return pade(&(a * odd), &even);
        }
    }
    // Scale by 2^-s so that the norm is at most θ_13: s counted exactly,
    // without a logarithm.
    let mut s = 0u32;
    let mut scaled_norm = norm;
    while scaled_norm > THETA_13 {
        scaled_norm /= 2.0;
        s += 1;
        if s > 1100 {
            return None;
        }
    }
    let f = 0.5f64.powi(s as i32);
    let (a1, a2) = (a * f, a2 * (f * f));
    let a4 = &a2 * &a2;
    let a6 = &a4 * &a2;
    let b = coefficients(13);
    let u_inner = &a6 * (&a6 * b[13] + &a4 * b[11] + &a2 * b[9])
        + &a6 * b[7]
        + &a4 * b[5]
        + &a2 * b[3]
        + &eye * b[1];
    let v = &a6 * (&a6 * b[12] + &a4 * b[10] + &a2 * b[8])
        + &a6 * b[6]
        + &a4 * b[4]
        + &a2 * b[2]
        + &eye * b[0];
    let mut r = pade(&(&a1 * u_inner), &v)?;
    for _ in 0..s {
        r = &r * &r;
    }
    r.iter().all(|v| v.is_finite()).then_some(r)
}

/// The approximant `(V − U)⁻¹ (V + U)`.
fn pade(u: &DMatrix<f64>, v: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let r = (v - u).lu().solve(&(v + u))?;
    r.iter().all(|v| v.is_finite()).then_some(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `e^A` by its Taylor series in exact steps for a small-norm matrix,
    /// for comparison.
    fn taylor(a: &DMatrix<f64>, terms: usize) -> DMatrix<f64> {
        let n = a.nrows();
        let mut sum = DMatrix::identity(n, n);
        let mut term = DMatrix::identity(n, n);
        for k in 1..terms {
            term = &term * a / k as f64;
            sum += &term;
        }
        sum
    }

    #[test]
    fn every_degree_matches_the_series() {
        // Norms inside each degree's θ and one needing scaling; the series
        // is summed with as many terms as it takes (tolerance 1e-13
        // relative to ‖e^A‖).
        let base =
            DMatrix::from_row_slice(3, 3, &[0.3, -1.2, 0.5, 0.7, -0.4, 0.2, -0.1, 0.9, 0.25]);
        for scale in [0.005, 0.08, 0.3, 0.7, 2.0, 6.0] {
            let a = &base * scale;
            let e = expm(&a).unwrap();
            let t = taylor(&a, 80);
            let err = (&e - &t).amax() / t.amax();
            assert!(err <= 1e-13, "scale {scale}: relative error {err:e}");
        }
    }

    #[test]
    fn rotation_and_decay_match_closed_forms() {
        // e^{[[0, w], [-w, 0]]} is a rotation by w; e^{-λ I} is e^{-λ} I.
        for w in [0.01, 1.0, 3.0, 40.0] {
            let a = DMatrix::from_row_slice(2, 2, &[0.0, w, -w, 0.0]);
            let e = expm(&a).unwrap();
            let want = DMatrix::from_row_slice(2, 2, &[w.cos(), w.sin(), -w.sin(), w.cos()]);
            // Squaring s times amplifies rounding by about 2^s.
            let tol = 1e-14 * (1.0 + w);
            assert!((&e - &want).amax() <= tol, "w = {w}: {e}");
        }
        let e = expm(&DMatrix::from_diagonal_element(4, 4, -7.5)).unwrap();
        let want = (-7.5f64).exp();
        for i in 0..4 {
            assert!((e[(i, i)] - want).abs() <= 1e-15);
        }
    }

    #[test]
    fn nonfinite_or_nonsquare_input_has_no_exponential() {
        assert!(expm(&DMatrix::from_element(2, 3, 1.0)).is_none());
        let mut a = DMatrix::zeros(2, 2);
        a[(0, 1)] = f64::NAN;
        assert!(expm(&a).is_none());
        assert!(expm(&DMatrix::from_element(2, 2, 1e300)).is_none());
    }
}

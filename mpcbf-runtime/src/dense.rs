//! Dense linear algebra on row-major slices, without allocation or panics
//! on bad numbers (a failed factorization returns `false`).

/// `y = A x` for an r×c matrix.
#[inline(always)]
pub fn matvec(a: &[f64], r: usize, c: usize, x: &[f64], y: &mut [f64]) {
    if c == 0 {
        y.iter_mut().take(r).for_each(|v| *v = 0.0);
        return;
    }
    for (y, row) in y.iter_mut().zip(a.chunks_exact(c)).take(r) {
        *y = dot(row, x);
    }
}

/// `y = Aᵀ x` for an r×c matrix (y has length c).
pub fn matvec_t(a: &[f64], r: usize, c: usize, x: &[f64], y: &mut [f64]) {
    for v in y.iter_mut().take(c) {
        *v = 0.0;
    }
    for i in 0..r {
        let xi = x[i];
        if xi != 0.0 {
            let row = &a[i * c..(i + 1) * c];
            for j in 0..c {
                y[j] += row[j] * xi;
            }
        }
    }
}

/// `x·y`.
#[inline(always)]
pub fn dot(x: &[f64], y: &[f64]) -> f64 {
    let mut acc = 0.0;
    for (a, b) in x.iter().zip(y) {
        acc += a * b;
    }
    acc
}

/// In-place Cholesky `M = L Lᵀ` of an n×n symmetric matrix; the strict
/// lower triangle receives `L` and the diagonal `1 / L_ii`, so that
/// [`cholesky_solve`] multiplies instead of dividing (a division costs
/// several multiplications' time, and the solver reuses each factor for
/// many right-hand sides). Returns `false` if `M` is not positive definite
/// (or not finite).
#[inline(always)]
pub fn cholesky(m: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = m[j * n + j];
        for k in 0..j {
            d -= m[j * n + k] * m[j * n + k];
        }
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let inv = 1.0 / sqrt(d);
        m[j * n + j] = inv;
        for i in j + 1..n {
            let mut v = m[i * n + j];
            for k in 0..j {
                v -= m[i * n + k] * m[j * n + k];
            }
            m[i * n + j] = v * inv;
        }
    }
    true
}

/// Solves `L Lᵀ x = b` in place, with the factor from [`cholesky`].
#[inline(always)]
pub fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i * n + k] * b[k];
        }
        b[i] = v * l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for k in i + 1..n {
            v -= l[k * n + i] * b[k];
        }
        b[i] = v * l[i * n + i];
    }
}

/// `√x` without `std` (`core` has no `f64::sqrt`): the SSE2 instruction on
/// x86_64, correctly rounded; NaN for negative input.
/// (With SSE2, which every x86_64 target has.)
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
#[inline(always)]
pub fn sqrt(x: f64) -> f64 {
    use core::arch::x86_64::{_mm_cvtsd_f64, _mm_set_sd, _mm_sqrt_pd};
    // SAFETY: the intrinsics need SSE2, which this item is compiled only
    // with (it is part of every x86_64 target's baseline); they touch no
    // memory.
    unsafe { _mm_cvtsd_f64(_mm_sqrt_pd(_mm_set_sd(x))) }
}

/// `√x` without `std` elsewhere: Newton's iteration from a bit-level first
/// guess, exact to the last bit or one away. Returns NaN for negative input.
#[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
pub fn sqrt(x: f64) -> f64 {
    if !(x > 0.0) {
        return if x == 0.0 { 0.0 } else { f64::NAN };
    }
    if !x.is_finite() {
        return x;
    }
    let mut y = f64::from_bits((x.to_bits() >> 1) + (1023u64 << 51));
    for _ in 0..6 {
        y = 0.5 * (y + x / y);
    }
    y
}

/// The largest absolute entry.
#[inline(always)]
pub fn amax(x: &[f64]) -> f64 {
    // Branch-free, so that the loop vectorizes; NaN is tracked on the side.
    let mut m = 0.0f64;
    let mut nan = false;
    for v in x {
        let a = if *v < 0.0 { -*v } else { *v };
        m = if a > m { a } else { m };
        nan |= a.is_nan();
    }
    if nan { f64::NAN } else { m }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sqrt_matches_known_values() {
        // Within 4 ulp of x after squaring (the SSE2 root is correctly
        // rounded; the portable Newton root is within one ulp).
        for x in [0.25, 2.0, 1e-300, 1e300, 12345.678] {
            let r = sqrt(x);
            assert!((r * r - x).abs() <= 4.0 * f64::EPSILON * x, "{x}");
        }
        assert_eq!(sqrt(0.0), 0.0);
        assert_eq!(sqrt(f64::INFINITY), f64::INFINITY);
        assert!(sqrt(-1.0).is_nan());
        assert!(sqrt(f64::NAN).is_nan());
    }

    #[test]
    fn amax_finds_the_largest_magnitude_and_reports_nan() {
        assert_eq!(amax(&[1.0, -3.5, 2.0]), 3.5);
        assert_eq!(amax(&[]), 0.0);
        assert!(amax(&[1.0, f64::NAN, 5.0]).is_nan());
        assert!(amax(&[f64::NAN]).is_nan());
    }

    #[test]
    fn cholesky_solves_spd_systems() {
        let mut m = [4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0];
        let a = m;
        assert!(cholesky(&mut m, 3));
        let mut b = [1.0, 2.0, 3.0];
        cholesky_solve(&m, 3, &mut b);
        for i in 0..3 {
            let r: f64 = (0..3).map(|j| a[i * 3 + j] * b[j]).sum();
            assert!((r - [1.0, 2.0, 3.0][i]).abs() <= 1e-12);
        }
        let mut bad = [1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky(&mut bad, 2));
    }
}

//! Cholesky (`dpotrf`, `dpotrs`) and LU with partial pivoting (`dgesv`):
//! LAPACK's unblocked algorithms (`dpotf2`, `dgetf2`), written out, so that
//! `info`, the untouched triangle and the pivot order are LAPACK's.

use core::ffi::{c_char, c_int};

use crate::fortran::{ch, int, set_info, view, view_mut};

/// Cholesky factorization of a symmetric positive definite matrix, in
/// place on its `uplo` triangle: `A = Uᵀ U` (`U`) or `A = L Lᵀ` (`L`). The
/// other triangle is not referenced. `info = j` if the leading minor of
/// order `j` is not positive definite; `−i` for a bad argument `i`.
///
/// # Safety
/// The Fortran LAPACK contract: valid pointers for the given sizes.
#[cfg_attr(not(feature = "unexported"), unsafe(no_mangle))]
pub unsafe extern "C" fn dpotrf_(
    uplo: *const c_char,
    n: *const c_int,
    a: *mut f64,
    lda: *const c_int,
    info: *mut c_int,
) {
    // SAFETY: every argument is valid by the LAPACK contract.
    unsafe {
        let u = ch(uplo);
        let (n, lda) = (int(n), int(lda));
        let bad = if !matches!(u, b'U' | b'L') {
            -1
        } else if n < 0 {
            -2
        } else if lda < n.max(1) {
            -4
        } else {
            0
        };
        set_info(info, bad);
        if bad != 0 || n == 0 {
            return;
        }
        let n = n as usize;
        let mut m = view_mut(a, n, n, lda as usize);
        // Work on the lower triangle: for `U`, entry (i, j) of L is
        // stored at (j, i).
        let upper = u == b'U';
        let at = |i: usize, j: usize| if upper { (j, i) } else { (i, j) };
        for j in 0..n {
            let mut d = m[at(j, j)];
            for l in 0..j {
                d -= m[at(j, l)] * m[at(j, l)];
            }
            if d.is_nan() || d <= 0.0 {
                m[at(j, j)] = d;
                set_info(info, (j + 1) as c_int);
                return;
            }
            let d = d.sqrt();
            m[at(j, j)] = d;
            for i in j + 1..n {
                let mut s = m[at(i, j)];
                for l in 0..j {
                    s -= m[at(i, l)] * m[at(j, l)];
                }
                m[at(i, j)] = s / d;
            }
        }
    }
}

/// Solves `A X = B` with the Cholesky factor from [`dpotrf_`]; `B` is
/// overwritten by `X`.
///
/// # Safety
/// The Fortran LAPACK contract: valid pointers for the given sizes.
#[cfg_attr(not(feature = "unexported"), unsafe(no_mangle))]
pub unsafe extern "C" fn dpotrs_(
    uplo: *const c_char,
    n: *const c_int,
    nrhs: *const c_int,
    a: *const f64,
    lda: *const c_int,
    b: *mut f64,
    ldb: *const c_int,
    info: *mut c_int,
) {
    // SAFETY: every argument is valid by the LAPACK contract.
    unsafe {
        let u = ch(uplo);
        let (n, nrhs, lda, ldb) = (int(n), int(nrhs), int(lda), int(ldb));
        let bad = if !matches!(u, b'U' | b'L') {
            -1
        } else if n < 0 {
            -2
        } else if nrhs < 0 {
            -3
        } else if lda < n.max(1) {
            -5
        } else if ldb < n.max(1) {
            -7
        } else {
            0
        };
        set_info(info, bad);
        if bad != 0 || n == 0 || nrhs == 0 {
            return;
        }
        let (n, nrhs) = (n as usize, nrhs as usize);
        let f = view(a, n, n, lda as usize);
        let mut x = view_mut(b, n, nrhs, ldb as usize);
        let upper = u == b'U';
        let l = |i: usize, j: usize| if upper { f[(j, i)] } else { f[(i, j)] };
        for c in 0..nrhs {
            // L y = b, then Lᵀ x = y.
            for i in 0..n {
                let mut s = x[(i, c)];
                for k in 0..i {
                    s -= l(i, k) * x[(k, c)];
                }
                x[(i, c)] = s / l(i, i);
            }
            for i in (0..n).rev() {
                let mut s = x[(i, c)];
                for k in i + 1..n {
                    s -= l(k, i) * x[(k, c)];
                }
                x[(i, c)] = s / l(i, i);
            }
        }
    }
}

/// Solves `A X = B` by LU factorization with partial pivoting,
/// `A = P L U`: `A` is overwritten by `L` (unit diagonal, not stored) and
/// `U`, `ipiv` holds the 1-based row interchanges, `B` is overwritten by
/// `X`. `info = i` if `U(i, i)` is exactly zero (no solution is computed).
///
/// # Safety
/// The Fortran LAPACK contract: valid pointers for the given sizes.
#[cfg_attr(not(feature = "unexported"), unsafe(no_mangle))]
pub unsafe extern "C" fn dgesv_(
    n: *const c_int,
    nrhs: *const c_int,
    a: *mut f64,
    lda: *const c_int,
    ipiv: *mut c_int,
    b: *mut f64,
    ldb: *const c_int,
    info: *mut c_int,
) {
    // SAFETY: every argument is valid by the LAPACK contract.
    unsafe {
        let (n, nrhs, lda, ldb) = (int(n), int(nrhs), int(lda), int(ldb));
        let bad = if n < 0 {
            -1
        } else if nrhs < 0 {
            -2
        } else if lda < n.max(1) {
            -4
        } else if ldb < n.max(1) {
            -7
        } else {
            0
        };
        set_info(info, bad);
        if bad != 0 || n == 0 {
            return;
        }
        let (n, nrhs) = (n as usize, nrhs as usize);
        let mut m = view_mut(a, n, n, lda as usize);
        let piv = core::slice::from_raw_parts_mut(ipiv, n);
        let mut singular = 0;
        for j in 0..n {
            // The first row of largest magnitude, as `idamax` picks it.
            let mut p = j;
            for i in j + 1..n {
                if m[(i, j)].abs() > m[(p, j)].abs() {
                    p = i;
                }
            }
            piv[j] = (p + 1) as c_int;
            if m[(p, j)] == 0.0 {
                if singular == 0 {
                    singular = j + 1;
                }
                continue;
            }
            if p != j {
                for c in 0..n {
                    let t = m[(j, c)];
                    m[(j, c)] = m[(p, c)];
                    m[(p, c)] = t;
                }
            }
            let d = m[(j, j)];
            for i in j + 1..n {
                m[(i, j)] /= d;
            }
            for c in j + 1..n {
                let t = m[(j, c)];
                if t != 0.0 {
                    for i in j + 1..n {
                        m[(i, c)] -= m[(i, j)] * t;
                    }
                }
            }
        }
        if singular != 0 {
            set_info(info, singular as c_int);
            return;
        }
        let mut x = view_mut(b, n, nrhs, ldb as usize);
        for c in 0..nrhs {
            for (j, &p) in piv.iter().enumerate() {
                let p = p as usize - 1;
                if p != j {
                    let t = x[(j, c)];
                    x[(j, c)] = x[(p, c)];
                    x[(p, c)] = t;
                }
            }
            for i in 0..n {
                let mut s = x[(i, c)];
                for k in 0..i {
                    s -= m[(i, k)] * x[(k, c)];
                }
                x[(i, c)] = s;
            }
            for i in (0..n).rev() {
                let mut s = x[(i, c)];
                for k in i + 1..n {
                    s -= m[(i, k)] * x[(k, c)];
                }
                x[(i, c)] = s / m[(i, i)];
            }
        }
    }
}

//! The five BLAS routines, as the reference loops: each output element
//! is one sum in one fixed order, so the results are the same on every
//! CPU (no kernel is picked at run time).
//!
//! Reference BLAS reports an invalid argument through `xerbla`, which stops
//! the program; these routines return without touching their outputs.

use core::ffi::{c_char, c_double, c_int};

use crate::fortran::{Strided, ViewMut, ch, int, view, view_mut};

/// Scales `y` by `beta`, with `beta = 0` setting it to zero (so NaN in `y`
/// is not propagated, as BLAS specifies).
unsafe fn scale(y: &Strided, beta: f64) {
    for i in 0..y.len {
        // SAFETY: `y` is valid for its length (callers' contract).
        unsafe {
            let v = if beta == 0.0 { 0.0 } else { beta * y.get(i) };
            y.set(i, v);
        }
    }
}

/// `C ← α op(A) op(B) + β C`, `op(X) = X` (`N`) or `Xᵀ` (`T`, `C`).
///
/// # Safety
/// The Fortran BLAS contract: valid pointers for the given sizes.
#[cfg_attr(not(feature = "unexported"), unsafe(no_mangle))]
pub unsafe extern "C" fn dgemm_(
    transa: *const c_char,
    transb: *const c_char,
    m: *const c_int,
    n: *const c_int,
    k: *const c_int,
    alpha: *const c_double,
    a: *const c_double,
    lda: *const c_int,
    b: *const c_double,
    ldb: *const c_int,
    beta: *const c_double,
    c: *mut c_double,
    ldc: *const c_int,
) {
    // SAFETY: every argument is valid by the BLAS contract.
    unsafe {
        let (ta, tb) = (ch(transa), ch(transb));
        let (m, n, k) = (int(m), int(n), int(k));
        let (lda, ldb, ldc) = (int(lda), int(ldb), int(ldc));
        let trans = |t: u8| matches!(t, b'T' | b'C');
        let rows_a = if trans(ta) { k } else { m };
        let rows_b = if trans(tb) { n } else { k };
        if !matches!(ta, b'N' | b'T' | b'C')
            || !matches!(tb, b'N' | b'T' | b'C')
            || m < 0
            || n < 0
            || k < 0
            || lda < rows_a.max(1)
            || ldb < rows_b.max(1)
            || ldc < m.max(1)
        {
            return;
        }
        let (m, n, k) = (m as usize, n as usize, k as usize);
        if m == 0 || n == 0 {
            return;
        }
        let mut cm = view_mut(c, m, n, ldc as usize);
        let (alpha, beta) = (*alpha, *beta);
        if beta == 0.0 {
            cm.fill(0.0);
        } else if beta != 1.0 {
            for j in 0..n {
                for i in 0..m {
                    cm[(i, j)] *= beta;
                }
            }
        }
        if alpha == 0.0 || k == 0 {
            return;
        }
        let am = if trans(ta) {
            view(a, k, m, lda as usize).transpose()
        } else {
            view(a, m, k, lda as usize)
        };
        let bm = if trans(tb) {
            view(b, n, k, ldb as usize).transpose()
        } else {
            view(b, k, n, ldb as usize)
        };
        // Each element is one dot product, summed in ascending `l`.
        for j in 0..n {
            for i in 0..m {
                let mut s = 0.0;
                for l in 0..k {
                    s += am[(i, l)] * bm[(l, j)];
                }
                cm[(i, j)] += alpha * s;
            }
        }
    }
}

/// `y ← α op(A) x + β y`.
///
/// # Safety
/// The Fortran BLAS contract: valid pointers for the given sizes.
#[cfg_attr(not(feature = "unexported"), unsafe(no_mangle))]
pub unsafe extern "C" fn dgemv_(
    trans: *const c_char,
    m: *const c_int,
    n: *const c_int,
    alpha: *const c_double,
    a: *const c_double,
    lda: *const c_int,
    x: *const c_double,
    incx: *const c_int,
    beta: *const c_double,
    y: *mut c_double,
    incy: *const c_int,
) {
    // SAFETY: every argument is valid by the BLAS contract.
    unsafe {
        let t = ch(trans);
        let (m, n, lda) = (int(m), int(n), int(lda));
        let (incx, incy) = (int(incx), int(incy));
        if !matches!(t, b'N' | b'T' | b'C')
            || m < 0
            || n < 0
            || lda < m.max(1)
            || incx == 0
            || incy == 0
        {
            return;
        }
        let (m, n) = (m as usize, n as usize);
        if m == 0 || n == 0 {
            return;
        }
        let tr = t != b'N';
        let (lx, ly) = if tr { (m, n) } else { (n, m) };
        let xv = Strided {
            p: x as *mut f64,
            len: lx,
            inc: incx as isize,
        };
        let yv = Strided {
            p: y,
            len: ly,
            inc: incy as isize,
        };
        let (alpha, beta) = (*alpha, *beta);
        if beta != 1.0 {
            scale(&yv, beta);
        }
        if alpha == 0.0 {
            return;
        }
        let am = view(a, m, n, lda as usize);
        if tr {
            for j in 0..n {
                let mut s = 0.0;
                for i in 0..m {
                    s += am[(i, j)] * xv.get(i);
                }
                yv.set(j, yv.get(j) + alpha * s);
            }
        } else {
            for j in 0..n {
                let t = alpha * xv.get(j);
                for i in 0..m {
                    yv.set(i, yv.get(i) + t * am[(i, j)]);
                }
            }
        }
    }
}

/// `y ← α A x + β y` for symmetric `A`, read from its `uplo` triangle.
///
/// # Safety
/// The Fortran BLAS contract: valid pointers for the given sizes.
#[cfg_attr(not(feature = "unexported"), unsafe(no_mangle))]
pub unsafe extern "C" fn dsymv_(
    uplo: *const c_char,
    n: *const c_int,
    alpha: *const c_double,
    a: *const c_double,
    lda: *const c_int,
    x: *const c_double,
    incx: *const c_int,
    beta: *const c_double,
    y: *mut c_double,
    incy: *const c_int,
) {
    // SAFETY: every argument is valid by the BLAS contract.
    unsafe {
        let u = ch(uplo);
        let (n, lda, incx, incy) = (int(n), int(lda), int(incx), int(incy));
        if !matches!(u, b'U' | b'L') || n < 0 || lda < n.max(1) || incx == 0 || incy == 0 {
            return;
        }
        let n = n as usize;
        if n == 0 {
            return;
        }
        let xv = Strided {
            p: x as *mut f64,
            len: n,
            inc: incx as isize,
        };
        let yv = Strided {
            p: y,
            len: n,
            inc: incy as isize,
        };
        let (alpha, beta) = (*alpha, *beta);
        if beta != 1.0 {
            scale(&yv, beta);
        }
        if alpha == 0.0 {
            return;
        }
        let am = view(a, n, n, lda as usize);
        // Entry (i, j) of the stored triangle serves (i, j) and (j, i).
        for j in 0..n {
            let t1 = alpha * xv.get(j);
            let mut t2 = 0.0;
            let rows = if u == b'U' { 0..j } else { j + 1..n };
            for i in rows {
                yv.set(i, yv.get(i) + t1 * am[(i, j)]);
                t2 += am[(i, j)] * xv.get(i);
            }
            yv.set(j, yv.get(j) + t1 * am[(j, j)] + alpha * t2);
        }
    }
}

/// The rows `i` of column `j` inside the `uplo` triangle of an `n × n`
/// matrix.
fn triangle(upper: bool, j: usize, n: usize) -> core::ops::Range<usize> {
    if upper { 0..j + 1 } else { j..n }
}

/// `C ← β C` on the `uplo` triangle, `β = 0` setting it to zero.
fn scale_triangle(c: &mut ViewMut<'_>, upper: bool, beta: f64) {
    let n = c.nrows();
    for j in 0..n {
        for i in triangle(upper, j, n) {
            c[(i, j)] = if beta == 0.0 { 0.0 } else { beta * c[(i, j)] };
        }
    }
}

/// `C ← α A Aᵀ + β C` (`N`, `A` is n×k) or `C ← α Aᵀ A + β C` (`T`, `C`;
/// `A` is k×n), on the `uplo` triangle of `C` only.
///
/// # Safety
/// The Fortran BLAS contract: valid pointers for the given sizes.
#[cfg_attr(not(feature = "unexported"), unsafe(no_mangle))]
pub unsafe extern "C" fn dsyrk_(
    uplo: *const c_char,
    trans: *const c_char,
    n: *const c_int,
    k: *const c_int,
    alpha: *const c_double,
    a: *const c_double,
    lda: *const c_int,
    beta: *const c_double,
    c: *mut c_double,
    ldc: *const c_int,
) {
    // SAFETY: every argument is valid by the BLAS contract.
    unsafe {
        let (u, t) = (ch(uplo), ch(trans));
        let (n, k, lda, ldc) = (int(n), int(k), int(lda), int(ldc));
        let tr = matches!(t, b'T' | b'C');
        let rows_a = if tr { k } else { n };
        if !matches!(u, b'U' | b'L')
            || !matches!(t, b'N' | b'T' | b'C')
            || n < 0
            || k < 0
            || lda < rows_a.max(1)
            || ldc < n.max(1)
        {
            return;
        }
        let (n, k) = (n as usize, k as usize);
        if n == 0 {
            return;
        }
        let upper = u == b'U';
        let mut cm = view_mut(c, n, n, ldc as usize);
        let (alpha, beta) = (*alpha, *beta);
        scale_triangle(&mut cm, upper, beta);
        if alpha == 0.0 || k == 0 {
            return;
        }
        if tr {
            let am = view(a, k, n, lda as usize);
            for j in 0..n {
                for i in triangle(upper, j, n) {
                    let mut s = 0.0;
                    for l in 0..k {
                        s += am[(l, i)] * am[(l, j)];
                    }
                    cm[(i, j)] += alpha * s;
                }
            }
        } else {
            let am = view(a, n, k, lda as usize);
            for j in 0..n {
                for l in 0..k {
                    let t = alpha * am[(j, l)];
                    for i in triangle(upper, j, n) {
                        cm[(i, j)] += t * am[(i, l)];
                    }
                }
            }
        }
    }
}

/// `C ← α (A Bᵀ + B Aᵀ) + β C` (`N`; `A`, `B` are n×k) or
/// `C ← α (Aᵀ B + Bᵀ A) + β C` (`T`, `C`; k×n), on the `uplo` triangle.
///
/// # Safety
/// The Fortran BLAS contract: valid pointers for the given sizes.
#[cfg_attr(not(feature = "unexported"), unsafe(no_mangle))]
pub unsafe extern "C" fn dsyr2k_(
    uplo: *const c_char,
    trans: *const c_char,
    n: *const c_int,
    k: *const c_int,
    alpha: *const c_double,
    a: *const c_double,
    lda: *const c_int,
    b: *const c_double,
    ldb: *const c_int,
    beta: *const c_double,
    c: *mut c_double,
    ldc: *const c_int,
) {
    // SAFETY: every argument is valid by the BLAS contract.
    unsafe {
        let (u, t) = (ch(uplo), ch(trans));
        let (n, k) = (int(n), int(k));
        let (lda, ldb, ldc) = (int(lda), int(ldb), int(ldc));
        let tr = matches!(t, b'T' | b'C');
        let rows = if tr { k } else { n };
        if !matches!(u, b'U' | b'L')
            || !matches!(t, b'N' | b'T' | b'C')
            || n < 0
            || k < 0
            || lda < rows.max(1)
            || ldb < rows.max(1)
            || ldc < n.max(1)
        {
            return;
        }
        let (n, k) = (n as usize, k as usize);
        if n == 0 {
            return;
        }
        let upper = u == b'U';
        let mut cm = view_mut(c, n, n, ldc as usize);
        let (alpha, beta) = (*alpha, *beta);
        scale_triangle(&mut cm, upper, beta);
        if alpha == 0.0 || k == 0 {
            return;
        }
        if tr {
            let (am, bm) = (view(a, k, n, lda as usize), view(b, k, n, ldb as usize));
            for j in 0..n {
                for i in triangle(upper, j, n) {
                    let mut s = 0.0;
                    for l in 0..k {
                        s += am[(l, i)] * bm[(l, j)] + bm[(l, i)] * am[(l, j)];
                    }
                    cm[(i, j)] += alpha * s;
                }
            }
        } else {
            let (am, bm) = (view(a, n, k, lda as usize), view(b, n, k, ldb as usize));
            for j in 0..n {
                for l in 0..k {
                    let (ta, tb) = (alpha * bm[(j, l)], alpha * am[(j, l)]);
                    for i in triangle(upper, j, n) {
                        cm[(i, j)] += am[(i, l)] * ta + bm[(i, l)] * tb;
                    }
                }
            }
        }
    }
}

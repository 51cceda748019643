//! The eigenvalue and singular value routines on the Jacobi methods of
//! [`crate::jacobi`]: `dsyevr` on the cyclic two-sided method, `dgesdd`
//! and `dgesvd` on the one-sided method. Both LAPACK SVDs give the same
//! factors here; they differ only in the arguments they accept and the
//! workspace they ask for.
//!
//! Workspace arguments are honoured as LAPACK defines them (a query with
//! `lwork = -1` returns the minimum, a smaller `lwork` is argument error);
//! the work itself is allocated here.

use core::ffi::{c_char, c_int};

use crate::fortran::{ch, int, set_info, view, view_mut};
use crate::jacobi::{self, Dense};

/// Writes `f(i, j)` for a `rows × cols` block into the column-major
/// buffer `dst` with leading dimension `ld`.
unsafe fn store(
    dst: *mut f64,
    ld: usize,
    rows: usize,
    cols: usize,
    f: impl Fn(usize, usize) -> f64,
) {
    // SAFETY: the caller's buffer holds `rows × cols` at `ld`.
    let mut d = unsafe { view_mut(dst, rows, cols, ld) };
    for j in 0..cols {
        for i in 0..rows {
            d[(i, j)] = f(i, j);
        }
    }
}

/// Eigenvalues (`jobz = N`) or eigenpairs (`V`) of a symmetric matrix read
/// from its `uplo` triangle: all of them (`range = A`), those in
/// `(vl, vu]` (`V`), or the `il`-th to `iu`-th smallest (`I`, 1-based), in
/// ascending order in `w`, with `m` their count and the eigenvectors in
/// the columns of `Z`. `abstol` is accepted and not needed: Jacobi's
/// accuracy is `O(ε‖A‖)` or better. `A` is left unchanged (LAPACK destroys it).
///
/// # Safety
/// The Fortran LAPACK contract: valid pointers for the given sizes.
#[cfg_attr(not(feature = "unexported"), unsafe(no_mangle))]
pub unsafe extern "C" fn dsyevr_(
    jobz: *const c_char,
    range: *const c_char,
    uplo: *const c_char,
    n: *const c_int,
    a: *mut f64,
    lda: *const c_int,
    vl: *const f64,
    vu: *const f64,
    il: *const c_int,
    iu: *const c_int,
    _abstol: *const f64,
    m: *mut c_int,
    w: *mut f64,
    z: *mut f64,
    ldz: *const c_int,
    isuppz: *mut c_int,
    work: *mut f64,
    lwork: *const c_int,
    iwork: *mut c_int,
    liwork: *const c_int,
    info: *mut c_int,
) {
    // SAFETY: every argument is valid by the LAPACK contract.
    unsafe {
        let (jz, rg, u) = (ch(jobz), ch(range), ch(uplo));
        let (n, lda, ldz) = (int(n), int(lda), int(ldz));
        let (lwork, liwork) = (int(lwork), int(liwork));
        let query = lwork == -1 || liwork == -1;
        let (lwmin, liwmin) = ((26 * n).max(1), (10 * n).max(1));
        let vectors = jz == b'V';
        let bad = if !matches!(jz, b'N' | b'V') {
            -1
        } else if !matches!(rg, b'A' | b'V' | b'I') {
            -2
        } else if !matches!(u, b'U' | b'L') {
            -3
        } else if n < 0 {
            -4
        } else if lda < n.max(1) {
            -6
        } else if rg == b'V' && n > 0 && ((*vl).is_nan() || (*vu).is_nan() || *vl >= *vu) {
            -8
        } else if rg == b'I' && (int(il) < 1.min(n) || int(il) > n.max(1)) {
            -9
        } else if rg == b'I' && (int(iu) < int(il).min(n) || int(iu) > n) {
            -10
        } else if ldz < 1 || (vectors && ldz < n) {
            -15
        } else if !query && lwork < lwmin {
            -18
        } else if !query && liwork < liwmin {
            -20
        } else {
            0
        };
        set_info(info, bad);
        if bad != 0 {
            return;
        }
        if query {
            *work = lwmin as f64;
            *iwork = liwmin as c_int;
            return;
        }
        *m = 0;
        if n == 0 {
            return;
        }
        let n = n as usize;
        let stored = view(a, n, n, lda as usize);
        let upper = u == b'U';
        let full = Dense::from_fn(n, n, |i, j| {
            let (r, c) = if (i <= j) == upper { (i, j) } else { (j, i) };
            stored[(r, c)]
        });
        let Some((values, vecs)) = jacobi::symmetric_eigen(full, vectors) else {
            set_info(info, 1);
            return;
        };
        let keep: Vec<usize> = (0..n)
            .filter(|&k| match rg {
                b'V' => *vl < values[k] && values[k] <= *vu,
                b'I' => (int(il) as usize..=int(iu) as usize).contains(&(k + 1)),
                _ => true,
            })
            .collect();
        *m = keep.len() as c_int;
        for (out, &k) in keep.iter().enumerate() {
            *w.add(out) = values[k];
        }
        if let Some(vecs) = vecs {
            let mut zm = view_mut(z, n, keep.len(), ldz as usize);
            for (out, &k) in keep.iter().enumerate() {
                let mut first = n;
                let mut last = 0;
                for i in 0..n {
                    zm[(i, out)] = vecs[(i, k)];
                    if vecs[(i, k)] != 0.0 {
                        first = first.min(i);
                        last = i;
                    }
                }
                *isuppz.add(2 * out) = (first.min(n - 1) + 1) as c_int;
                *isuppz.add(2 * out + 1) = (last + 1) as c_int;
            }
        }
    }
}

/// The singular value decomposition `A = U Σ Vᵀ` of an m×n matrix, or its
/// failure as `info > 0`.
unsafe fn svd(a: *const f64, m: usize, n: usize, lda: usize, thin: bool) -> Option<jacobi::Svd> {
    // SAFETY: the caller's `A` is m×n at `lda`.
    let am = unsafe { view(a, m, n, lda) };
    jacobi::svd(&Dense::from_fn(m, n, |i, j| am[(i, j)]), !thin)
}

/// The SVD by divide and conquer: `jobz = A` (all of `U`, m×m, and `Vᵀ`,
/// n×n), `S` (the first min(m, n) of each), `O` (those, with `U`
/// overwriting `A` when m ≥ n, else `Vᵀ`), `N` (singular values only),
/// in descending order in `s`.
///
/// # Safety
/// The Fortran LAPACK contract: valid pointers for the given sizes.
#[cfg_attr(not(feature = "unexported"), unsafe(no_mangle))]
pub unsafe extern "C" fn dgesdd_(
    jobz: *const c_char,
    m: *const c_int,
    n: *const c_int,
    a: *mut f64,
    lda: *const c_int,
    s: *mut f64,
    u: *mut f64,
    ldu: *const c_int,
    vt: *mut f64,
    ldvt: *const c_int,
    work: *mut f64,
    lwork: *const c_int,
    _iwork: *mut c_int,
    info: *mut c_int,
) {
    // SAFETY: every argument is valid by the LAPACK contract.
    unsafe {
        let jz = ch(jobz);
        let (m, n, lda, ldu, ldvt, lwork) =
            (int(m), int(n), int(lda), int(ldu), int(ldvt), int(lwork));
        let (mn, mx) = (m.min(n).max(0), m.max(n).max(0));
        let lwmin = match jz {
            b'N' => 3 * mn + mx.max(7 * mn),
            b'O' => 3 * mn + mx.max(5 * mn * mn + 4 * mn),
            _ => 4 * mn * mn + 6 * mn + mx,
        }
        .max(1);
        let tall = m >= n;
        let bad = if !matches!(jz, b'A' | b'S' | b'O' | b'N') {
            -1
        } else if m < 0 {
            -2
        } else if n < 0 {
            -3
        } else if lda < m.max(1) {
            -5
        } else if ldu < 1 || ((jz == b'A' || jz == b'S' || (jz == b'O' && !tall)) && ldu < m) {
            -8
        } else if ldvt < 1
            || (jz == b'A' && ldvt < n)
            || (jz == b'S' && ldvt < mn)
            || (jz == b'O' && tall && ldvt < n)
        {
            -10
        } else if lwork != -1 && lwork < lwmin {
            -12
        } else {
            0
        };
        set_info(info, bad);
        if bad != 0 {
            return;
        }
        if lwork == -1 {
            *work = lwmin as f64;
            return;
        }
        if mn == 0 {
            return;
        }
        let (m, n, mn) = (m as usize, n as usize, mn as usize);
        let Some(f) = svd(a, m, n, lda as usize, jz != b'A') else {
            set_info(info, 1);
            return;
        };
        for k in 0..mn {
            *s.add(k) = f.s[k];
        }
        let (um, vm) = (&f.u, &f.v);
        let (ucols, vrows) = (um.cols, vm.cols);
        let u_at = |i: usize, j: usize| um[(i, j)];
        let vt_at = |i: usize, j: usize| vm[(j, i)];
        match jz {
            b'A' | b'S' => {
                store(u, ldu as usize, m, ucols, u_at);
                store(vt, ldvt as usize, vrows, n, vt_at);
            }
            b'O' if tall => {
                store(a, lda as usize, m, ucols, u_at);
                store(vt, ldvt as usize, vrows, n, vt_at);
            }
            b'O' => {
                store(u, ldu as usize, m, ucols, u_at);
                store(a, lda as usize, vrows, n, vt_at);
            }
            _ => {}
        }
    }
}

/// The SVD by `dgesvd`'s arguments: `jobu` and `jobvt` each `A` (all of
/// `U` or `Vᵀ`), `S` (the first min(m, n)), `O` (those, overwriting `A`;
/// not both) or `N` (none); singular values in descending order in `s`.
///
/// # Safety
/// The Fortran LAPACK contract: valid pointers for the given sizes.
#[cfg_attr(not(feature = "unexported"), unsafe(no_mangle))]
pub unsafe extern "C" fn dgesvd_(
    jobu: *const c_char,
    jobvt: *const c_char,
    m: *const c_int,
    n: *const c_int,
    a: *mut f64,
    lda: *const c_int,
    s: *mut f64,
    u: *mut f64,
    ldu: *const c_int,
    vt: *mut f64,
    ldvt: *const c_int,
    work: *mut f64,
    lwork: *const c_int,
    info: *mut c_int,
) {
    // SAFETY: every argument is valid by the LAPACK contract.
    unsafe {
        let (ju, jv) = (ch(jobu), ch(jobvt));
        let (m, n, lda, ldu, ldvt, lwork) =
            (int(m), int(n), int(lda), int(ldu), int(ldvt), int(lwork));
        let (mn, mx) = (m.min(n).max(0), m.max(n).max(0));
        let lwmin = (3 * mn + mx).max(5 * mn).max(1);
        let job = |c: u8| matches!(c, b'A' | b'S' | b'O' | b'N');
        let bad = if !job(ju) {
            -1
        } else if !job(jv) || (ju == b'O' && jv == b'O') {
            -2
        } else if m < 0 {
            -3
        } else if n < 0 {
            -4
        } else if lda < m.max(1) {
            -6
        } else if ldu < 1 || (matches!(ju, b'A' | b'S') && ldu < m) {
            -9
        } else if ldvt < 1 || (jv == b'A' && ldvt < n) || (jv == b'S' && ldvt < mn) {
            -11
        } else if lwork != -1 && lwork < lwmin {
            -13
        } else {
            0
        };
        set_info(info, bad);
        if bad != 0 {
            return;
        }
        if lwork == -1 {
            *work = lwmin as f64;
            return;
        }
        if mn == 0 {
            return;
        }
        let (m, n, mn) = (m as usize, n as usize, mn as usize);
        let full = ju == b'A' || jv == b'A';
        let Some(f) = svd(a, m, n, lda as usize, !full) else {
            set_info(info, 1);
            return;
        };
        for k in 0..mn {
            *s.add(k) = f.s[k];
        }
        let (um, vm) = (&f.u, &f.v);
        let u_at = |i: usize, j: usize| um[(i, j)];
        let vt_at = |i: usize, j: usize| vm[(j, i)];
        match ju {
            b'A' => store(u, ldu as usize, m, m, u_at),
            b'S' => store(u, ldu as usize, m, mn, u_at),
            b'O' => store(a, lda as usize, m, mn, u_at),
            _ => {}
        }
        match jv {
            b'A' => store(vt, ldvt as usize, n, n, vt_at),
            b'S' => store(vt, ldvt as usize, mn, n, vt_at),
            b'O' => store(a, lda as usize, mn, n, vt_at),
            _ => {}
        }
    }
}

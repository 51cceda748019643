//! The eigenvalue and singular value routines on faer's decompositions:
//! `dsyevr` on `Mat::self_adjoint_eigen` (Householder tridiagonalization
//! and divide and conquer), `dgesdd` and `dgesvd` on `Mat::svd` /
//! `Mat::thin_svd` (bidiagonalization and divide and conquer). Both LAPACK
//! SVDs give the same factors here; they differ only in the arguments
//! they accept and the workspace they ask for.
//!
//! Workspace arguments are honoured as LAPACK defines them (a query with
//! `lwork = -1` returns the minimum, a smaller `lwork` is argument error);
//! the work itself is allocated by faer.

use core::ffi::{c_char, c_int};

use faer::{Mat, MatRef, Side};

use crate::args::{ch, int, set_info, view, view_mut};

/// Copies `src` into the column-major buffer `dst` with leading dimension
/// `ld`.
unsafe fn store(src: MatRef<'_, f64>, dst: *mut f64, ld: usize) {
    // SAFETY: the caller's buffer holds `src`'s shape at `ld`.
    let mut d = unsafe { view_mut(dst, src.nrows(), src.ncols(), ld) };
    d.copy_from(src);
}

/// Eigenvalues (`jobz = N`) or eigenpairs (`V`) of a symmetric matrix read
/// from its `uplo` triangle: all of them (`range = A`), those in
/// `(vl, vu]` (`V`), or the `il`-th to `iu`-th smallest (`I`, 1-based), in
/// ascending order in `w`, with `m` their count and the eigenvectors in
/// the columns of `Z`. `abstol` is accepted and not needed: faer's
/// accuracy is `O(ε‖A‖)`. `A` is left unchanged (LAPACK destroys it).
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
        let full = Mat::<f64>::from_fn(n, n, |i, j| {
            let (r, c) = if (i <= j) == upper { (i, j) } else { (j, i) };
            stored[(r, c)]
        });
        let Ok(evd) = full.self_adjoint_eigen(Side::Lower) else {
            set_info(info, 1);
            return;
        };
        let values = evd.S().column_vector();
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
        if vectors {
            let vecs = evd.U();
            let mut zm = view_mut(z, n, keep.len(), ldz as usize);
            for (out, &k) in keep.iter().enumerate() {
                let col = vecs.col(k);
                let mut first = n;
                let mut last = 0;
                for i in 0..n {
                    zm[(i, out)] = col[i];
                    if col[i] != 0.0 {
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
unsafe fn svd(
    a: *const f64,
    m: usize,
    n: usize,
    lda: usize,
    thin: bool,
) -> Option<faer::linalg::solvers::Svd<f64>> {
    // SAFETY: the caller's `A` is m×n at `lda`.
    let am = unsafe { view(a, m, n, lda) };
    if thin { am.thin_svd() } else { am.svd() }.ok()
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
            *s.add(k) = f.S().column_vector()[k];
        }
        let (um, vtm) = (f.U(), f.V().transpose());
        match jz {
            b'A' | b'S' => {
                store(um, u, ldu as usize);
                store(vtm, vt, ldvt as usize);
            }
            b'O' if tall => {
                store(um, a, lda as usize);
                store(vtm, vt, ldvt as usize);
            }
            b'O' => {
                store(um, u, ldu as usize);
                store(vtm, a, lda as usize);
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
            *s.add(k) = f.S().column_vector()[k];
        }
        let (um, vtm) = (f.U(), f.V().transpose());
        match ju {
            b'A' => store(um, u, ldu as usize),
            b'S' => store(um.get(.., ..mn), u, ldu as usize),
            b'O' => store(um.get(.., ..mn), a, lda as usize),
            _ => {}
        }
        match jv {
            b'A' => store(vtm, vt, ldvt as usize),
            b'S' => store(vtm.get(..mn, ..), vt, ldvt as usize),
            b'O' => store(vtm.get(..mn, ..), a, lda as usize),
            _ => {}
        }
    }
}

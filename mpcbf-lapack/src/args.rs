//! Reading Fortran arguments: every argument is a pointer, matrices are
//! column-major with a leading dimension, characters are single bytes.

use core::ffi::{c_char, c_int};

use faer::{MatMut, MatRef};

/// The upper-cased byte of a character argument.
///
/// # Safety
/// `c` points to a readable byte.
pub(crate) unsafe fn ch(c: *const c_char) -> u8 {
    // SAFETY: the caller passes a valid character argument.
    (unsafe { *c } as u8).to_ascii_uppercase()
}

/// An integer argument.
///
/// # Safety
/// `i` points to a readable `c_int`.
pub(crate) unsafe fn int(i: *const c_int) -> i64 {
    // SAFETY: the caller passes a valid integer argument.
    i64::from(unsafe { *i })
}

/// The number of elements a column-major `rows × cols` matrix with leading
/// dimension `ld` spans.
pub(crate) fn span(rows: usize, cols: usize, ld: usize) -> usize {
    if rows == 0 || cols == 0 {
        0
    } else {
        ld * (cols - 1) + rows
    }
}

/// A view of a column-major matrix.
///
/// # Safety
/// `p` points to at least `span(rows, cols, ld)` readable elements (any
/// pointer when that is zero), not written while the view lives, and
/// `ld ≥ rows`.
pub(crate) unsafe fn view<'a>(
    p: *const f64,
    rows: usize,
    cols: usize,
    ld: usize,
) -> MatRef<'a, f64> {
    let n = span(rows, cols, ld);
    let data: &[f64] = if n == 0 {
        &[]
    } else {
        // SAFETY: the caller guarantees `n` readable elements.
        unsafe { core::slice::from_raw_parts(p, n) }
    };
    MatRef::from_column_major_slice_with_stride(data, rows, cols, ld.max(1))
}

/// A mutable view of a column-major matrix.
///
/// # Safety
/// As for [`view`], with the elements writable and not otherwise accessed
/// while the view lives.
pub(crate) unsafe fn view_mut<'a>(
    p: *mut f64,
    rows: usize,
    cols: usize,
    ld: usize,
) -> MatMut<'a, f64> {
    let n = span(rows, cols, ld);
    let data: &mut [f64] = if n == 0 {
        &mut []
    } else {
        // SAFETY: the caller guarantees `n` writable elements.
        unsafe { core::slice::from_raw_parts_mut(p, n) }
    };
    MatMut::from_column_major_slice_with_stride_mut(data, rows, cols, ld.max(1))
}

/// A strided vector argument of `len` elements with increment `inc`
/// (negative: the vector starts at the end, as BLAS defines).
pub(crate) struct Strided {
    pub(crate) p: *mut f64,
    pub(crate) len: usize,
    pub(crate) inc: isize,
}

impl Strided {
    /// The offset of element `i`.
    fn at(&self, i: usize) -> isize {
        if self.inc >= 0 {
            i as isize * self.inc
        } else {
            (self.len as isize - 1 - i as isize) * -self.inc
        }
    }

    /// Element `i`.
    ///
    /// # Safety
    /// The vector's `len` elements at stride `inc` are readable.
    pub(crate) unsafe fn get(&self, i: usize) -> f64 {
        // SAFETY: in bounds by the caller's guarantee.
        unsafe { *self.p.offset(self.at(i)) }
    }

    /// Sets element `i`.
    ///
    /// # Safety
    /// The vector's `len` elements at stride `inc` are writable.
    pub(crate) unsafe fn set(&self, i: usize, v: f64) {
        // SAFETY: in bounds by the caller's guarantee.
        unsafe { *self.p.offset(self.at(i)) = v }
    }
}

/// Writes an `info` result.
///
/// # Safety
/// `info` points to a writable `c_int`.
pub(crate) unsafe fn set_info(info: *mut c_int, v: c_int) {
    // SAFETY: the caller passes a valid `info` argument.
    unsafe { *info = v }
}

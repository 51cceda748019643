//! Reading Fortran arguments: every argument is a pointer, matrices are
//! column-major with a leading dimension, characters are single bytes.

use core::ffi::{c_char, c_int};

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

/// A read-only view of a column-major matrix, possibly transposed.
#[derive(Clone, Copy)]
pub(crate) struct View<'a> {
    data: &'a [f64],
    rows: usize,
    cols: usize,
    ld: usize,
    transposed: bool,
}

impl View<'_> {
    /// The view of the transpose (no data moves).
    pub(crate) fn transpose(self) -> Self {
        Self {
            rows: self.cols,
            cols: self.rows,
            transposed: !self.transposed,
            ..self
        }
    }
}

impl core::ops::Index<(usize, usize)> for View<'_> {
    type Output = f64;
    fn index(&self, (i, j): (usize, usize)) -> &f64 {
        debug_assert!(i < self.rows && j < self.cols);
        let (r, c) = if self.transposed { (j, i) } else { (i, j) };
        &self.data[r + c * self.ld]
    }
}

/// A mutable view of a column-major matrix.
pub(crate) struct ViewMut<'a> {
    data: &'a mut [f64],
    rows: usize,
    cols: usize,
    ld: usize,
}

impl ViewMut<'_> {
    /// The number of rows.
    pub(crate) fn nrows(&self) -> usize {
        self.rows
    }

    /// Sets every element to `v`.
    pub(crate) fn fill(&mut self, v: f64) {
        for j in 0..self.cols {
            for i in 0..self.rows {
                self[(i, j)] = v;
            }
        }
    }
}

impl core::ops::Index<(usize, usize)> for ViewMut<'_> {
    type Output = f64;
    fn index(&self, (i, j): (usize, usize)) -> &f64 {
        debug_assert!(i < self.rows && j < self.cols);
        &self.data[i + j * self.ld]
    }
}

impl core::ops::IndexMut<(usize, usize)> for ViewMut<'_> {
    fn index_mut(&mut self, (i, j): (usize, usize)) -> &mut f64 {
        debug_assert!(i < self.rows && j < self.cols);
        &mut self.data[i + j * self.ld]
    }
}

/// A view of a column-major matrix.
///
/// # Safety
/// `p` points to at least `span(rows, cols, ld)` readable elements (any
/// pointer when that is zero), not written while the view lives, and
/// `ld ≥ rows`.
pub(crate) unsafe fn view<'a>(p: *const f64, rows: usize, cols: usize, ld: usize) -> View<'a> {
    let n = span(rows, cols, ld);
    let data: &[f64] = if n == 0 {
        &[]
    } else {
        // SAFETY: the caller guarantees `n` readable elements.
        unsafe { core::slice::from_raw_parts(p, n) }
    };
    View {
        data,
        rows,
        cols,
        ld,
        transposed: false,
    }
}

/// A mutable view of a column-major matrix.
///
/// # Safety
/// As for [`view`], with the elements writable and not otherwise accessed
/// while the view lives.
pub(crate) unsafe fn view_mut<'a>(p: *mut f64, rows: usize, cols: usize, ld: usize) -> ViewMut<'a> {
    let n = span(rows, cols, ld);
    let data: &mut [f64] = if n == 0 {
        &mut []
    } else {
        // SAFETY: the caller guarantees `n` writable elements.
        unsafe { core::slice::from_raw_parts_mut(p, n) }
    };
    ViewMut {
        data,
        rows,
        cols,
        ld,
    }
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

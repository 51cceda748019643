//! The C entry points that need no controller: one step of the exact
//! model, the continuous field, the safe set's margins at a state, and a
//! status's name. They
//! keep the boundary's rules (`super`'s module documentation): pointers
//! checked, data copied whole, no allocation, no panic.

use super::{CStatus, check, read, write};
use crate::model::Model;

/// One step of the exact discretized model: `x_next = f(x, u)`, the model
/// every plan is verified on, for closed loops and tests in C.
///
/// # Safety
/// `x` points to `NX` readable doubles, `u` to `NU`, `x_next` to `NX`
/// writable ones (they may overlap).
pub unsafe fn model_step<M: Model + Default, const NX: usize, const NU: usize>(
    x: *const f64,
    u: *const f64,
    x_next: *mut f64,
) -> CStatus {
    // SAFETY: the caller's contract.
    unsafe { apply::<NX, NU>(|x, u, out| M::default().step(x, u, out), x, u, x_next) }
}

/// The continuous-time field `x_dot = f(x) + g(x) u` through `field` (the
/// generated `field` function of a spec in continuous time), with the
/// boundary's checks: pointers checked, data copied whole.
///
/// # Safety
/// `x` points to `NX` readable doubles, `u` to `NU`, `x_dot` to `NX`
/// writable ones (they may overlap).
pub unsafe fn field<const NX: usize, const NU: usize>(
    field: fn(&[f64; NX], &[f64; NU], &mut [f64; NX]),
    x: *const f64,
    u: *const f64,
    x_dot: *mut f64,
) -> CStatus {
    // SAFETY: the caller's contract.
    unsafe { apply::<NX, NU>(field, x, u, x_dot) }
}

/// `out = map(x, u)` across the boundary: the output pointer checked
/// first, both inputs read whole before anything is written.
///
/// # Safety
/// As [`model_step`].
unsafe fn apply<const NX: usize, const NU: usize>(
    map: impl FnOnce(&[f64; NX], &[f64; NU], &mut [f64; NX]),
    x: *const f64,
    u: *const f64,
    out: *mut f64,
) -> CStatus {
    if let Err(e) = check(out) {
        return e;
    }
    // SAFETY: the caller's contract.
    unsafe {
        let (x, u): ([f64; NX], [f64; NU]) = match (read(x), read(u)) {
            (Ok(x), Ok(u)) => (x, u),
            (Err(e), _) | (_, Err(e)) => return e,
        };
        let mut next = [0.0; NX];
        map(&x, &u, &mut next);
        write(out, &next);
    }
    CStatus::Ok
}

/// The name of the status with C code `code` (`"OPTIMAL"`, …), a static
/// NUL-terminated string, or `"UNKNOWN"` for a code that is no status.
pub fn status_name(code: i32) -> *const core::ffi::c_char {
    CStatus::from_code(code)
        .map_or(c"UNKNOWN", CStatus::name)
        .as_ptr()
}

/// The margins of the safe set's rows at `x`, `g_i(x)` (the state is safe
/// when every one is at least 0), into `margins` (`NS` doubles), and the
/// least of them into `least`; either output may be null. A state with NaN
/// or infinity is [`CStatus::InvalidState`] and writes nothing.
///
/// # Safety
/// `x` is null or points to `NX` readable doubles; `margins` is null or
/// points to `NS` writable doubles, `least` to one.
pub unsafe fn safe_margin<M: Model + Default, const NX: usize, const NS: usize>(
    x: *const f64,
    margins: *mut f64,
    least: *mut f64,
) -> CStatus {
    for p in [margins, least] {
        if !p.is_null()
            && let Err(e) = check(p)
        {
            return e;
        }
    }
    // SAFETY: the caller's contract.
    let x: [f64; NX] = match unsafe { read(x) } {
        Ok(x) => x,
        Err(e) => return e,
    };
    if x.iter().any(|v| !v.is_finite()) {
        return CStatus::InvalidState;
    }
    let mut g = [0.0; NS];
    M::default().safe_values(&x, &mut g);
    // NaN stays NaN: `min` would drop it.
    let low = g.iter().fold(
        f64::INFINITY,
        |m, &v| if v < m || v.is_nan() { v } else { m },
    );
    // SAFETY: checked above; the caller's contract.
    unsafe {
        if !margins.is_null() {
            write(margins, &g);
        }
        if !least.is_null() {
            least.write(low);
        }
    }
    CStatus::Ok
}

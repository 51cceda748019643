//! Workspace layouts written once.
//!
//! The controller and the solver each carve one caller-provided slice into
//! named areas at the start of every call: exact-length views let the
//! optimizer prove every index in bounds, which is what keeps the step
//! path free of panics. A layout has three parts that must agree (the
//! length, the carving and, for areas read after a solve, their offsets);
//! [`layout!`] writes all three from one table.

/// Splits exactly `len` floats off the front of `buf`, or `None` if fewer
/// are left.
#[inline(always)]
pub fn cut<'a>(buf: &mut &'a mut [f64], len: usize) -> Option<&'a mut [f64]> {
    let (head, tail) = core::mem::take(buf).split_at_mut_checked(len)?;
    *buf = tail;
    Some(head)
}

/// Declares a workspace layout from one table of areas:
///
/// ```text
/// layout! {
///     /// Docs of the view.
///     pub struct Areas<'a>, offsets AreasAt, sizes Sizes { nx, n } {
///         /// What `x` holds.
///         x: (n + 1) * nx,
///         …
///     }
/// }
/// ```
///
/// gives the view `Areas<'a>` (one `&'a mut [f64]` per area, in table
/// order), `Areas::len(sizes)` (the floats it takes, a `const fn`),
/// `Areas::carve(buf, sizes)` (the view and the rest of `buf`, or `None` if
/// `buf` is too short) and `Areas::at(sizes)`, the range of every area as
/// an `AreasAt` with the same field names. The sizes struct is destructured
/// with the pattern given, so the lengths read like the mathematics.
macro_rules! layout {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident<$lt:lifetime>, offsets $at:ident, sizes $sizes:ident { $($var:ident),* $(,)? } {
            $( $(#[$fmeta:meta])* $field:ident : $len:expr ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        $vis struct $name<$lt> {
            $( $(#[$fmeta])* pub $field: &$lt mut [f64], )*
        }

        #[doc = concat!("Where each area of [`", stringify!($name), "`] lies in the workspace.")]
        #[derive(Debug, Clone, PartialEq, Eq)]
        #[allow(dead_code)]
        $vis struct $at {
            $( $(#[$fmeta])* pub $field: core::ops::Range<usize>, )*
        }

        #[allow(dead_code, clippy::identity_op)]
        impl<$lt> $name<$lt> {
            /// Floats the layout takes.
            #[inline(always)]
            pub const fn len(sizes: $sizes) -> usize {
                let $sizes { $($var),* } = sizes;
                0 $( + $len )*
            }

            /// Carves the areas off the front of `buf`; the rest of `buf`
            /// comes back beside them.
            #[inline(always)]
            pub fn carve(buf: &$lt mut [f64], sizes: $sizes) -> Option<(Self, &$lt mut [f64])> {
                let $sizes { $($var),* } = sizes;
                let mut rest = buf;
                let view = $name {
                    $( $field: $crate::layout::cut(&mut rest, $len)?, )*
                };
                Some((view, rest))
            }

            /// The range of every area. Inlined, so that a caller that
            /// reads one range computes only that one.
            #[inline(always)]
            pub const fn at(sizes: $sizes) -> $at {
                let $sizes { $($var),* } = sizes;
                let mut at = 0;
                $at {
                    $( $field: {
                        let start = at;
                        at += $len;
                        start..at
                    }, )*
                }
            }
        }
    };
}

pub(crate) use layout;

#[cfg(test)]
pub(crate) mod tests {
    extern crate std;
    use std::vec;

    /// Checks one layout at one size: the ranges tile `0..len` in table
    /// order, carving exactly `len` floats succeeds with nothing left and
    /// puts every area where its range says, and one float fewer fails.
    /// `carve` returns the carved areas' (start, length) relative to the
    /// buffer, or `None`.
    pub fn agrees(
        len: usize,
        ranges: &[core::ops::Range<usize>],
        carve: impl Fn(&mut [f64]) -> Option<(std::vec::Vec<(usize, usize)>, usize)>,
    ) {
        let mut at = 0;
        for r in ranges {
            assert_eq!(r.start, at, "areas are contiguous, in table order");
            at = r.end;
        }
        assert_eq!(at, len, "the ranges end where the length says");
        let mut buf = vec![0.0; len];
        let (areas, rest) = carve(&mut buf).expect("carving exactly `len` floats succeeds");
        assert_eq!(rest, 0, "nothing is left over");
        let found: std::vec::Vec<(usize, usize)> =
            ranges.iter().map(|r| (r.start, r.end - r.start)).collect();
        assert_eq!(areas, found, "each area lies where its range says");
        if len > 0 {
            let mut short = vec![0.0; len - 1];
            assert!(carve(&mut short).is_none(), "one float short fails");
        }
    }

    /// Where `part` lies in `whole`, as (start, length) in floats.
    pub fn offset(whole: *const f64, part: &[f64]) -> (usize, usize) {
        let bytes = (part.as_ptr() as usize) - (whole as usize);
        (bytes / core::mem::size_of::<f64>(), part.len())
    }
}

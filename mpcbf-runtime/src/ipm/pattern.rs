//! The nonzero patterns of the dynamics' `A` and `B` as bit masks, one
//! `u64` per row and per column, so that products with them run over the
//! nonzero entries alone. Real systems' matrices are sparse (the
//! quadrotor's `A_d` has 26 nonzeros of 144, its `B_d` 12 of 48).
//!
//! A mask's set bits are visited in ascending order, which is the order of
//! the dense loops: every sum adds the same terms in the same order,
//! starting from the same value, and a skipped term is a product with an
//! exact zero. So the masked products give the dense ones' results to the
//! bit (the closed loops are identical).
//!
//! The masks are stored as bits in `f64` work areas (like
//! `ipm::single_code`); an index read from a mask is checked against the
//! slice it reads, so no product can index out of bounds.

use super::Shape;

/// From this many dynamic states (`Shape::na`) on, the Riccati products
/// run over the masks of `A` and `B`: below it the fully unrolled dense
/// products cost fewer instructions (the double integrator, 4 states:
/// 77.3 M dense against 78.5 M masked on `step_profile`), above it the
/// masks save about a fifth of the quadrotor's products.
pub(crate) const SPARSE_FROM: usize = 6;

/// The widest state and input a mask covers: one bit per entry of a `u64`.
pub(crate) const MASK_BITS: usize = 64;

/// Whether the Riccati products of a stage use masks (built per stage when
/// the dynamics vary along the horizon).
#[inline(always)]
pub(super) const fn sparse(s: Shape) -> bool {
    s.na >= SPARSE_FROM && s.nx <= MASK_BITS && s.nu <= MASK_BITS
}

/// Whether the rollouts and the adjoint recursion use masks too: only for
/// the same `A`, `B` at every stage, whose masks are built once per solve.
#[inline(always)]
pub(super) const fn whole<const V: bool>(s: Shape) -> bool {
    !V && sparse(s) && s.na >= WHOLE_FROM
}

/// From this many dynamic states on, the rollouts, the direction's forward
/// pass and the adjoint recursion use the masks too. Below it their dense
/// inner products unroll fully and are cheaper: with masks from 4 states
/// on, the double integrator counted +8 % instructions; the quadrotor (12
/// states) saves 7 % (202.8 M → 188.1 M, with the masked Riccati products).
pub(crate) const WHOLE_FROM: usize = 8;

/// The masks of one `A` (its leading `na × na` block) and `B`.
pub(super) struct Masks<'v> {
    /// Row `i` of `A`: bit `j` set when `a_ij ≠ 0` (`nx` of them).
    pub(super) a_rows: &'v [f64],
    /// Column `j` of `A`: bit `i` set when `a_ij ≠ 0` (`nx`).
    pub(super) a_cols: &'v [f64],
    /// Row `i` of `B`: bit `j` set when `b_ij ≠ 0` (`nx`).
    pub(super) b_rows: &'v [f64],
    /// Column `j` of `B`: bit `i` set when `b_ij ≠ 0` (`nu`).
    pub(super) b_cols: &'v [f64],
}

/// The masks in a solve's four mask areas, when `used` (else `None`: the
/// products run dense). Taking the areas one by one, not the whole work
/// view, lets a caller borrow other areas beside them.
#[inline(always)]
pub(super) fn masks<'v>(
    used: bool,
    a_rows: &'v [f64],
    a_cols: &'v [f64],
    b_rows: &'v [f64],
    b_cols: &'v [f64],
) -> Option<Masks<'v>> {
    used.then_some(Masks {
        a_rows,
        a_cols,
        b_rows,
        b_cols,
    })
}

/// Mask `i` of an area, empty past its end.
#[inline(always)]
pub(super) fn mask(area: &[f64], i: usize) -> u64 {
    area.get(i).map_or(0, |m| m.to_bits())
}

/// Writes the masks of `a` (row-major `nx × nx`, nonzero only in its
/// leading `na × na` block) and `b` (`nx × nu`) into the four areas. A NaN
/// counts as nonzero, so it reaches the products as it would densely.
#[inline(always)]
pub(super) fn build(
    a: &[f64],
    b: &[f64],
    s: Shape,
    a_rows: &mut [f64],
    a_cols: &mut [f64],
    b_rows: &mut [f64],
    b_cols: &mut [f64],
) {
    let (nx, nu, na) = (s.nx, s.nu, s.na.min(MASK_BITS));
    for (i, (ar, br)) in a_rows
        .iter_mut()
        .zip(b_rows.iter_mut())
        .enumerate()
        .take(nx)
    {
        let mut row = 0u64;
        if i < na {
            for (j, v) in a.iter().skip(i * nx).take(na).enumerate() {
                row |= ((*v != 0.0) as u64) << j;
            }
        }
        *ar = f64::from_bits(row);
        let mut row = 0u64;
        for (j, v) in b.iter().skip(i * nu).take(nu.min(MASK_BITS)).enumerate() {
            row |= ((*v != 0.0) as u64) << j;
        }
        *br = f64::from_bits(row);
    }
    // Columns from the rows: bit i of column j is bit j of row i.
    let column = |rows: &[f64], j: usize| {
        let mut col = 0u64;
        for (i, r) in rows.iter().enumerate().take(nx.min(MASK_BITS)) {
            col |= (r.to_bits().checked_shr(j as u32).unwrap_or(0) & 1) << i;
        }
        f64::from_bits(col)
    };
    for (j, ac) in a_cols.iter_mut().enumerate().take(nx) {
        *ac = column(a_rows, j);
    }
    for (j, bc) in b_cols.iter_mut().enumerate().take(nu) {
        *bc = column(b_rows, j);
    }
}

/// The set bits of `mask` below `limit`, ascending: the indices of a row's
/// or column's nonzeros.
#[inline(always)]
pub(super) fn ones(mask: u64, limit: usize) -> Ones {
    Ones { bits: mask, limit }
}

/// The iterator of [`ones`].
pub(super) struct Ones {
    bits: u64,
    limit: usize,
}

impl Iterator for Ones {
    type Item = usize;

    #[inline(always)]
    fn next(&mut self) -> Option<usize> {
        if self.bits == 0 {
            return None;
        }
        let j = self.bits.trailing_zeros() as usize;
        self.bits &= self.bits - 1;
        // Ascending, so every later bit is past the limit too.
        (j < self.limit).then_some(j)
    }
}

/// `Σ_j row[j]·x[j]` over the set bits `j` of `mask`, ascending.
#[inline(always)]
pub(super) fn dot(mask: u64, row: &[f64], x: &[f64]) -> f64 {
    let mut acc = 0.0;
    for j in ones(mask, MASK_BITS) {
        if let (Some(a), Some(b)) = (row.get(j), x.get(j)) {
            acc += a * b;
        }
    }
    acc
}

/// `init + Σ_i m[i·stride + j]·x[i]` over the set bits `i` of `mask`,
/// ascending: a product with column `j` of a row-major matrix.
#[inline(always)]
pub(super) fn col_dot(init: f64, mask: u64, m: &[f64], stride: usize, j: usize, x: &[f64]) -> f64 {
    let mut acc = init;
    for i in ones(mask, MASK_BITS) {
        if let (Some(a), Some(b)) = (m.get(i * stride + j), x.get(i)) {
            acc += a * b;
        }
    }
    acc
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec;

    #[test]
    fn masks_name_the_nonzeros_and_masked_products_equal_dense_ones() {
        // A 5 × 5 with its leading 4 × 4 block sparse, B 5 × 2.
        let s = Shape {
            nx: 5,
            nu: 2,
            n: 1,
            p: 0,
            na: 4,
        };
        #[rustfmt::skip]
        let a = [
            1.0, 0.0, 0.5, 0.0, 0.0,
            0.0, 1.0, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, -2.0, 0.0,
            f64::NAN, 0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 0.0, 0.0,
        ];
        let b = [0.0, 1.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 0.0, -1.0];
        let (mut ar, mut ac, mut br, mut bc) =
            (vec![0.0; 5], vec![0.0; 5], vec![0.0; 5], vec![0.0; 2]);
        build(&a, &b, s, &mut ar, &mut ac, &mut br, &mut bc);
        let bits = |v: &[f64]| v.iter().map(|m| m.to_bits()).collect::<std::vec::Vec<_>>();
        assert_eq!(bits(&ar), [0b0101, 0b0010, 0b1000, 0b1001, 0]);
        assert_eq!(bits(&ac), [0b1001, 0b0010, 0b0001, 0b1100, 0]);
        assert_eq!(bits(&br), [0b10, 0, 0b01, 0, 0b10]);
        assert_eq!(bits(&bc), [0b00100, 0b10001]);
        // Products equal the dense sums to the bit (tolerance 0) where the
        // row is finite, and stay NaN where it holds one.
        let x = [0.3, -1.7, 2.9, 0.125, 4.0];
        for i in 0..4 {
            let dense = (0..4).fold(0.0, |acc, j| acc + a[i * 5 + j] * x[j]);
            let masked = dot(mask(&ar, i), &a[i * 5..], &x);
            assert!(dense.to_bits() == masked.to_bits() || (dense.is_nan() && masked.is_nan()));
        }
        for j in 0..2 {
            let dense = (0..5).fold(0.25, |acc, i| acc + b[i * 2 + j] * x[i]);
            assert_eq!(
                dense.to_bits(),
                col_dot(0.25, mask(&bc, j), &b, 2, j, &x).to_bits()
            );
        }
    }
}

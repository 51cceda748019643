//! The robust conditions of a set of polynomial dynamics (docs/robust.md,
//! "Polynomial dynamics"): the closed loop's Lipschitz matrix over the
//! set's box, the drift a disturbance leaves at the end of a shifted plan,
//! and the level the set's invariance certificate must prove. Shared by
//! synthesis and verification, so both speak about the same numbers.

use mpcbf_dsl::problem::ControlAffine;
use nalgebra::{DMatrix, DVector};

use crate::certify::certificate::CertifiedSet;
use crate::certify::interval::{self, Interval, up};
use crate::certify::rigor::UNIT_ROUNDOFF;
use crate::certify::sampling_gap::Field;
use crate::certify::tube::nonlinear::mul_up;
use crate::certify::tube::{self, Tube};

/// Sub-boxes per state of the closed loop's Lipschitz bound over a set's
/// bounding box.
const SET_CUTS: usize = 4;

/// `L ≥ |∂δ⁺/∂δ|` entrywise over the box `|δ_i| ≤ √X_ii + extra_i`, for
/// the set's linear law `u = ū + Kδ`: the closed loop's Lipschitz matrix
/// over the set's bounding box widened by `extra`.
pub fn closed_loop_lipschitz(
    map: &ControlAffine,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
    extra: &[f64],
) -> DMatrix<f64> {
    let n = set.center.len();
    let field = Field::of(map, n);
    // √(P⁻¹)_ii for the exact stored P, from a proven enclosure of the
    // diagonal around the float inverse (a 1e-9 relative widening of the
    // float inverse alone fails once cond(P) passes about 1e7). Without
    // one, the box is unbounded and so is L: the set does not verify.
    let Some(diagonal) = crate::certify::rigor::inverse_diagonal_bound(&set.x_inv, x) else {
        return DMatrix::from_element(n, n, f64::INFINITY);
    };
    let half: Vec<f64> = (0..n)
        .map(|i| up(up(diagonal[i].max(0.0).sqrt() * (1.0 + 2.0 * UNIT_ROUNDOFF)) + extra[i]))
        .collect();
    let deviations: Vec<(f64, f64)> = half.iter().map(|h| (-h, *h)).collect();
    let mut l = DMatrix::zeros(n, n);
    for d in interval::sub_boxes(&deviations, SET_CUTS) {
        let xs: Vec<Interval> = d
            .iter()
            .zip(&set.center)
            .map(|(d, c)| Interval::point(*c).add(*d))
            .collect();
        let us: Vec<Interval> = (0..set.input.len())
            .map(|j| {
                (0..n).fold(Interval::point(set.input[j]), |acc, i| {
                    acc.add(Interval::point(set.k[(j, i)]).mul(d[i]))
                })
            })
            .collect();
        for i in 0..n {
            for k in 0..n {
                let v = field.closed(&set.k, i, k, &xs, &us);
                l[(i, k)] = f64::max(l[(i, k)], v.mag());
            }
        }
    }
    l
}

/// The generators of the drift a first-stage disturbance leaves at the
/// end of a shifted plan that ended in the set, after the local law's
/// step: `diag(L d̄_{N−1})`, with `L` the closed loop's Lipschitz matrix
/// over the set's box widened by `d̄_{N−1}`.
pub fn terminal_generators(
    map: &ControlAffine,
    t: &Tube,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
) -> DMatrix<f64> {
    let n = set.center.len();
    let drift: Vec<f64> = (0..n)
        .map(|i| {
            (0..t.terminal.ncols())
                .map(|j| t.terminal[(i, j)].abs())
                .sum()
        })
        .collect();
    let l = closed_loop_lipschitz(map, set, x, &drift);
    tube::diagonal(&mul_up(&l, &drift))
}

/// The level `ρ²` a robust polynomial set's invariance certificate must
/// prove (`V(δ⁺) ≤ ρ²` on the set), so that the backup and terminal
/// conditions hold with `slack` to spare; `None` if the disturbance leaves
/// no room at any level.
pub fn needed_level(
    map: &ControlAffine,
    t: &Tube,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
    slack: f64,
) -> Option<f64> {
    let zero = DVector::zeros(set.center.len());
    let p = &set.x_inv;
    let backup = tube::max_norm(p, &zero, &t.disturbance);
    let terminal = tube::max_norm(p, &zero, &terminal_generators(map, t, set, x));
    let rho = 1.0 - backup.max(terminal) - slack;

    (rho > 0.0).then_some(rho * rho)
}

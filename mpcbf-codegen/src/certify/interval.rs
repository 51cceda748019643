//! Interval arithmetic rounded outward, and the boxes the proofs range
//! over: the safe set's bounding box, the input box and their sub-boxes.
//! Every bound the certify pass proves by intervals (the sampling gap,
//! the nonlinear tube, the robust polynomial conditions, rigor's
//! rounding) is built from these, so one ulp step covers every
//! operation's rounding.

use mpcbf_dsl::Problem;
use mpcbf_dsl::bounds::StateBound;
use mpcbf_dsl::problem::SafeConstraint;
use mpcbf_dsl::poly::Polynomial;

/// A closed interval `[lo, hi]`, arithmetic rounded outward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

/// The next float below `x` (toward −∞); infinities and NaN unchanged.
pub(crate) fn down(x: f64) -> f64 {
    if !x.is_finite() {
        return x;
    }
    if x == 0.0 {
        return -f64::from_bits(1);
    }
    let b = x.to_bits();
    f64::from_bits(if x > 0.0 { b - 1 } else { b + 1 })
}

/// The next float above `x`.
pub(crate) fn up(x: f64) -> f64 {
    -down(-x)
}

impl Interval {
    /// `[lo, hi]`.
    pub fn new(lo: f64, hi: f64) -> Interval {
        Interval { lo, hi }
    }

    /// The point `x`.
    pub fn point(x: f64) -> Interval {
        Interval { lo: x, hi: x }
    }

    pub(crate) fn add(self, o: Interval) -> Interval {
        Interval::new(down(self.lo + o.lo), up(self.hi + o.hi))
    }

    pub(crate) fn mul(self, o: Interval) -> Interval {
        let p = [
            self.lo * o.lo,
            self.lo * o.hi,
            self.hi * o.lo,
            self.hi * o.hi,
        ];
        let lo = p.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = p.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Interval::new(down(lo), up(hi))
    }

    pub(crate) fn pow(self, e: u32) -> Interval {
        if e == 0 {
            return Interval::point(1.0);
        }
        let mut r = self;
        for _ in 1..e {
            r = r.mul(self);
        }
        // An even power is never negative, though the product of an
        // interval around 0 with itself has a negative end.
        if e % 2 == 0 {
            r.lo = r.lo.max(0.0);
        }
        r
    }

    /// The larger of `|lo|` and `|hi|`.
    pub fn mag(self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }

    pub(crate) fn hull(self, o: Interval) -> Interval {
        Interval::new(self.lo.min(o.lo), self.hi.max(o.hi))
    }

    pub(crate) fn contains(self, o: Interval) -> bool {
        self.lo <= o.lo && o.hi <= self.hi
    }
}

/// `p` over the box `x` (one interval per variable).
pub(crate) fn eval(p: &Polynomial, x: &[Interval]) -> Interval {
    let mut acc = Interval::point(0.0);
    for (mono, c) in p.terms() {
        let mut t = Interval::point(c);
        for (e, xi) in mono.0.iter().zip(x) {
            if *e > 0 {
                t = t.mul(xi.pow(*e));
            }
        }
        acc = acc.add(t);
    }
    acc
}
/// The input box as intervals.
pub(crate) fn input_box(p: &Problem) -> Vec<Interval> {
    p.u_lower()
        .iter()
        .zip(p.u_upper())
        .map(|(&l, h)| Interval::new(l, h))
        .collect()
}

/// The `cuts^n` sub-boxes of `states`, each cut into `cuts` equal pieces
/// per state, rounded outward so that together they cover the box.
pub(crate) fn sub_boxes(
    states: &[(f64, f64)],
    cuts: usize,
) -> impl Iterator<Item = Vec<Interval>> + '_ {
    let cuts = cuts.max(1);
    let total = cuts.saturating_pow(states.len() as u32);
    (0..total).map(move |idx| {
        // The sub-box by its index in base `cuts`.
        let mut r = idx;
        states
            .iter()
            .map(|&(lo, hi)| {
                let k = r % cuts;
                r /= cuts;
                let w = (hi - lo) / cuts as f64;
                Interval::new(down(lo + k as f64 * w), up(lo + (k + 1) as f64 * w))
            })
            .collect()
    })
}

/// A box around `{g_i ≥ 0 for all i}`: each state's tightest bounds from
/// the constraints that bound it alone (`mpcbf_dsl::bounds::StateBound`:
/// `a x_k + b ≥ 0`, or an axis-aligned ellipsoid `c + Σ_k b_k x_k −
/// Σ_k a_k x_k² ≥ 0`), intersected and rounded outward. `None` if a state
/// stays unbounded.
pub fn safe_box(safe: &[SafeConstraint], n: usize) -> Option<Vec<(f64, f64)>> {
    let mut bounds = vec![(f64::NEG_INFINITY, f64::INFINITY); n];
    for c in safe {
        match StateBound::of(c, n) {
            Some(StateBound::Linear { state, a, b }) => {
                let bound = -b / a;
                let r = &mut bounds[state];
                if a > 0.0 {
                    r.0 = r.0.max(down(bound));
                } else {
                    r.1 = r.1.min(up(bound));
                }
            }
            Some(StateBound::Ellipsoid { c, lin, curv }) => {
                let curved: Vec<usize> = (0..n).filter(|&k| curv[k] > 0.0).collect();
                // c + Σ b x − Σ a x² = r − Σ a (x − m)², m = b / 2a,
                // r = c + Σ b²/4a; `r` in interval arithmetic: its terms may
                // nearly cancel.
                let mut r = Interval::point(c);
                for &k in &curved {
                    let b = Interval::point(lin[k]);
                    r = r.add(b.mul(b).mul(Interval::point(up(1.0 / (4.0 * curv[k])))));
                }
                let r = r.hi;
                if r < 0.0 {
                    continue;
                }
                for &k in &curved {
                    let a = curv[k];
                    let m = lin[k] / (2.0 * a);
                    // sqrt and the divisions are correctly rounded; the
                    // factor covers them and the rounding of `m`.
                    let w = up((r / a).sqrt() * (1.0 + 1e-12));
                    let b = &mut bounds[k];
                    b.0 = b.0.max(down(m - w));
                    b.1 = b.1.min(up(m + w));
                }
            }
            None => {}
        }
    }
    bounds
        .iter()
        .all(|(l, h)| l.is_finite() && h.is_finite() && l <= h)
        .then_some(bounds)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outward_rounding_contains_the_exact_result() {
        let a = Interval::point(0.1);
        let s = a.add(Interval::point(0.2));
        // The exact sum of the two doubles, 0.30000000000000001665…, lies
        // between the doubles 0.3 and 0.30000000000000004 (the rounded
        // sum); the interval must hold both.
        assert!(s.lo <= 0.3 && s.hi >= 0.30000000000000004);
        assert!(s.hi - s.lo < 1e-15);
        let sq = Interval::new(-2.0, 3.0).pow(2);
        assert_eq!(sq.lo, 0.0);
        assert!(sq.hi >= 9.0);
    }
}

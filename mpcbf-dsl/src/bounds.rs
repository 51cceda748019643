//! Which states a safe-set constraint bounds on its own, and how: the
//! shapes that a box around the safe set is read from.
//!
//! Two passes draw such a box. Validation places `auto` fixed points on a
//! grid over it ([`placement_box`], in plain floating point: it only places
//! points, each certified on its own later), and the certificate passes
//! (sampling gap, tube, interval bounds) enclose the field over it
//! (`mpcbf_codegen::certify::interval::safe_box`, with outward rounding).
//! Both read the constraints through [`StateBound`], so they agree on which
//! constraints bound which states.
use crate::problem::SafeConstraint;

/// How one constraint `g(x) ≥ 0` bounds single states, if it does.
#[derive(Debug, Clone, PartialEq)]
pub enum StateBound {
    /// `a·x_k + b ≥ 0` with `a ≠ 0`: a bound on `x_k` alone, below when
    /// `a > 0` and above when `a < 0`.
    Linear {
        /// The state `k`.
        state: usize,
        /// `a`.
        a: f64,
        /// `b`.
        b: f64,
    },
    /// `c + Σ_k b_k x_k − Σ_k a_k x_k² ≥ 0` with every `a_k > 0` on the
    /// states it names and no cross terms: an axis-aligned ellipsoid (a
    /// disc, a ball), `r − Σ_k a_k (x_k − m_k)² ≥ 0` with `m_k = b_k / 2a_k`
    /// and `r = c + Σ_k b_k² / 4a_k`. It bounds every state it names.
    Ellipsoid {
        /// `c`.
        c: f64,
        /// `b_k` per state (0 where the state has no linear term).
        lin: Vec<f64>,
        /// `a_k` per state (0 for the states it does not name).
        curv: Vec<f64>,
    },
}

impl StateBound {
    /// The shape of `g ≥ 0` over `n` states, or `None` when it bounds no
    /// state alone (a halfspace over several states, an obstacle, cross
    /// terms, higher degrees).
    pub fn of(g: &SafeConstraint, n: usize) -> Option<StateBound> {
        let (mut c, mut lin, mut quad) = (0.0, vec![0.0; n], vec![0.0; n]);
        for (mono, coef) in g.g.terms() {
            let mut nonzero = mono.0.iter().enumerate().filter(|(_, e)| **e > 0);
            match (nonzero.next(), nonzero.next()) {
                (None, _) => c += coef,
                (Some((k, 1)), None) if k < n => lin[k] += coef,
                (Some((k, 2)), None) if k < n => quad[k] += coef,
                _ => return None,
            }
        }
        if quad.iter().all(|&q| q == 0.0) {
            let mut vars = (0..n).filter(|&k| lin[k] != 0.0);
            return match (vars.next(), vars.next()) {
                (Some(state), None) => Some(StateBound::Linear {
                    state,
                    a: lin[state],
                    b: c,
                }),
                _ => None,
            };
        }
        // Every state with a linear term must be curved too, and every
        // curvature negative (`−a_k x_k²`).
        if quad.iter().any(|&q| q > 0.0) || (0..n).any(|k| lin[k] != 0.0 && quad[k] == 0.0) {
            return None;
        }
        Some(StateBound::Ellipsoid {
            c,
            lin,
            curv: quad.iter().map(|q| -q).collect(),
        })
    }
}

/// Each state's tightest bounds among the safe set's constraints that bound
/// it alone ([`StateBound`]), in floating point without outward rounding:
/// `(−∞, ∞)` where no constraint bounds the state, and an empty range
/// (`lo > hi`) where they contradict. For placing grid points only; the
/// certificates use a rigorously rounded box.
pub fn placement_box(safe: &[SafeConstraint], n: usize) -> Vec<(f64, f64)> {
    let mut bounds = vec![(f64::NEG_INFINITY, f64::INFINITY); n];
    for g in safe {
        match StateBound::of(g, n) {
            Some(StateBound::Linear { state, a, b }) => {
                let bound = -b / a;
                let r = &mut bounds[state];
                if a > 0.0 {
                    r.0 = r.0.max(bound);
                } else {
                    r.1 = r.1.min(bound);
                }
            }
            Some(StateBound::Ellipsoid { c, lin, curv }) => {
                let r: f64 = c
                    + (0..n)
                        .filter(|&k| curv[k] > 0.0)
                        .map(|k| lin[k] * lin[k] / (4.0 * curv[k]))
                        .sum::<f64>();
                if r < 0.0 {
                    continue;
                }
                for k in (0..n).filter(|&k| curv[k] > 0.0) {
                    let (m, w) = (lin[k] / (2.0 * curv[k]), (r / curv[k]).sqrt());
                    let b = &mut bounds[k];
                    b.0 = b.0.max(m - w);
                    b.1 = b.1.min(m + w);
                }
            }
            None => {}
        }
    }
    bounds
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::poly::{Monomial, Polynomial};
    use crate::problem::ConstraintKind;

    fn constraint(terms: &[(&[u32], f64)]) -> SafeConstraint {
        let mut g = Polynomial::zero(2);
        for (e, c) in terms {
            g.add_term(Monomial(e.to_vec()), *c);
        }
        SafeConstraint {
            source: String::new(),
            line: 1,
            degree: g.degree(),
            g,
            kind: ConstraintKind::Quadratic,
        }
    }

    #[test]
    fn a_disc_bounds_both_states_and_an_obstacle_neither() {
        // 4 − x² − y² ≥ 0, and (x − 1)² + y² − 0.25 ≥ 0.
        let disc = constraint(&[(&[0, 0], 4.0), (&[2, 0], -1.0), (&[0, 2], -1.0)]);
        let obstacle = constraint(&[
            (&[2, 0], 1.0),
            (&[1, 0], -2.0),
            (&[0, 0], 0.75),
            (&[0, 2], 1.0),
        ]);
        let b = placement_box(&[disc, obstacle], 2);
        // Tolerance: one rounding of sqrt(4) = 2.
        for (lo, hi) in b {
            assert!(
                (lo + 2.0).abs() < 1e-15 && (hi - 2.0).abs() < 1e-15,
                "{lo} {hi}"
            );
        }
    }

    #[test]
    fn an_offset_ellipse_and_a_halfspace_intersect() {
        // 1 − (x − 1)²/4 − y² ≥ 0 = 0.75 + 0.5x − 0.25x² − y², and x ≤ 2.
        let ellipse = constraint(&[
            (&[0, 0], 0.75),
            (&[1, 0], 0.5),
            (&[2, 0], -0.25),
            (&[0, 2], -1.0),
        ]);
        let wall = constraint(&[(&[0, 0], 2.0), (&[1, 0], -1.0)]);
        let b = placement_box(&[ellipse, wall], 2);
        // Tolerance: a few roundings of quantities of order 1.
        let close = |a: f64, b: f64| (a - b).abs() < 1e-14;
        assert!(close(b[0].0, -1.0) && close(b[0].1, 2.0), "{:?}", b[0]);
        assert!(close(b[1].0, -1.0) && close(b[1].1, 1.0), "{:?}", b[1]);
    }

    #[test]
    fn cross_terms_and_halfspaces_over_two_states_bound_nothing() {
        let tilted = constraint(&[
            (&[0, 0], 4.0),
            (&[2, 0], -1.0),
            (&[1, 1], 0.5),
            (&[0, 2], -1.0),
        ]);
        let diagonal = constraint(&[(&[0, 0], 1.0), (&[1, 0], -1.0), (&[0, 1], -1.0)]);
        assert_eq!(StateBound::of(&tilted, 2), None);
        assert_eq!(StateBound::of(&diagonal, 2), None);
        assert!(
            placement_box(&[tilted, diagonal], 2)
                .iter()
                .all(|&(lo, hi)| lo == f64::NEG_INFINITY && hi == f64::INFINITY)
        );
    }
}

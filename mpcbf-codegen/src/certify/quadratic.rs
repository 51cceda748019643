//! Safe-set constraints seen from a fixed point, as quadratic forms, and the
//! S-lemma machinery shared by synthesis and verification.
//!
//! Around a center `x̄`, a constraint of degree ≤ 2 reads
//! `q(δ) = δᵀQδ + 2 bᵀδ + c ≥ 0` with `δ = x − x̄`. The ellipsoid
//! `{δ : δᵀPδ ≤ 1}` lies inside `{q ≥ 0}` if and only if (S-lemma, exact
//! for one constraint) some `λ ≥ 0` makes
//! `N(λ) = [[Q + λP, b], [bᵀ, c − λ]] ⪰ 0`. `N` is affine in `λ`, so its
//! smallest eigenvalue is concave in `λ` and a golden-section search finds
//! the best multiplier without any solver.

use mpcbf_dsl::poly::Monomial;
use mpcbf_dsl::Polynomial;
use nalgebra::{DMatrix, DVector};

/// `q(δ) = δᵀQδ + 2 bᵀδ + c`.
#[derive(Debug, Clone, PartialEq)]
pub struct Quadratic {
    /// The symmetric quadratic part.
    pub q: DMatrix<f64>,
    /// Half the linear part.
    pub b: DVector<f64>,
    /// The value at the center.
    pub c: f64,
}

impl Quadratic {
    /// The constraint `g` shifted to `center`, or `None` if its degree is
    /// above 2.
    pub fn around(g: &Polynomial, center: &[f64]) -> Option<Quadratic> {
        if g.degree() > 2 {
            return None;
        }
        let n = g.nvars();
        let s = g.shift(center);
        let mut q = DMatrix::zeros(n, n);
        let mut b = DVector::zeros(n);
        for i in 0..n {
            b[i] = s.coeff(&Monomial::var(n, i)) / 2.0;
            for j in 0..n {
                let mut e = vec![0u32; n];
                e[i] += 1;
                e[j] += 1;
                let v = s.coeff(&Monomial(e));
                q[(i, j)] = if i == j { v } else { v / 2.0 };
            }
        }
        Some(Quadratic {
            q,
            b,
            c: s.coeff(&Monomial::one(n)),
        })
    }

    /// Whether it is affine (a halfspace).
    pub fn is_affine(&self) -> bool {
        self.q.iter().all(|v| *v == 0.0)
    }

    /// The S-lemma matrix `N(λ)` for the ellipsoid `δᵀPδ ≤ 1`.
    pub fn s_lemma(&self, p: &DMatrix<f64>, lambda: f64) -> DMatrix<f64> {
        let n = self.q.nrows();
        let mut m = DMatrix::zeros(n + 1, n + 1);
        m.view_mut((0, 0), (n, n))
            .copy_from(&(&self.q + p * lambda));
        for i in 0..n {
            m[(i, n)] = self.b[i];
            m[(n, i)] = self.b[i];
        }
        m[(n, n)] = self.c - lambda;
        m
    }

    /// The multiplier `λ ∈ [0, c]` maximizing the smallest eigenvalue of
    /// the *normalized* S-lemma matrix `D N(λ) D` (unit diagonal scaling by
    /// `P`'s and `c`'s magnitudes), and that eigenvalue. A positive value
    /// certifies containment.
    pub fn best_multiplier(&self, p: &DMatrix<f64>) -> (f64, f64) {
        if self.c <= 0.0 {
            return (0.0, -1.0);
        }
        let score = |l: f64| normalized_min_eig(&self.s_lemma(p, l), p, self.c);
        // Golden-section search on a concave function over [0, c].
        let (mut lo, mut hi) = (0.0, self.c);
        let g = (5f64.sqrt() - 1.0) / 2.0;
        let mut x1 = hi - g * (hi - lo);
        let mut x2 = lo + g * (hi - lo);
        let (mut f1, mut f2) = (score(x1), score(x2));
        for _ in 0..80 {
            if f1 < f2 {
                lo = x1;
                x1 = x2;
                f1 = f2;
                x2 = lo + g * (hi - lo);
                f2 = score(x2);
            } else {
                hi = x2;
                x2 = x1;
                f2 = f1;
                x1 = hi - g * (hi - lo);
                f1 = score(x1);
            }
        }
        let l = (lo + hi) / 2.0;
        (l, score(l))
    }
}

/// The smallest eigenvalue of `D M D` where `D` rescales the state block by
/// `1/sqrt(λ_max(P))` and the last entry by `1/sqrt(c)`, so that margins
/// are comparable across constraints and units.
pub fn normalized_min_eig(m: &DMatrix<f64>, p: &DMatrix<f64>, c: f64) -> f64 {
    let n = p.nrows();
    let pmax = crate::certify::linalg::max_eig(p).max(f64::MIN_POSITIVE);
    let mut d = DMatrix::identity(n + 1, n + 1);
    for i in 0..n {
        d[(i, i)] = 1.0 / pmax.sqrt();
    }
    d[(n, n)] = 1.0 / c.abs().max(f64::MIN_POSITIVE).sqrt();
    crate::certify::linalg::min_eig(&(&d * m * &d))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit disc around the origin contains the disc of radius 0.5 and
    /// not the one of radius 1.5 (margins to 1e-6).
    #[test]
    fn s_lemma_decides_disc_containment() {
        let g = Polynomial::constant(2, 1.0)
            .sub(&Polynomial::var(2, 0).pow(2))
            .sub(&Polynomial::var(2, 1).pow(2));
        let q = Quadratic::around(&g, &[0.0, 0.0]).unwrap();
        let inside = DMatrix::identity(2, 2) * 4.0; // radius 0.5
        let outside = DMatrix::identity(2, 2) / 2.25; // radius 1.5
        assert!(q.best_multiplier(&inside).1 > 1e-6);
        assert!(q.best_multiplier(&outside).1 < -1e-6);
    }

    /// An obstacle disc of radius 0.4 at distance 1 from the center: a ball
    /// of radius 0.5 avoids it, one of radius 0.7 does not.
    #[test]
    fn s_lemma_decides_obstacle_avoidance() {
        let x = Polynomial::var(2, 0).sub(&Polynomial::constant(2, 1.0));
        let g = x
            .pow(2)
            .add(&Polynomial::var(2, 1).pow(2))
            .sub(&Polynomial::constant(2, 0.16));
        let q = Quadratic::around(&g, &[0.0, 0.0]).unwrap();
        assert!(q.best_multiplier(&(DMatrix::identity(2, 2) / 0.25)).1 > 1e-6);
        assert!(q.best_multiplier(&(DMatrix::identity(2, 2) / 0.49)).1 < -1e-6);
    }
}

//! The equilibrium manifold of polynomial dynamics for `auto` fixed points:
//! `{x̄ : f_d(x̄) + g_d(x̄) ū = x̄ for some ū}`, which is curved.
//!
//! It is parametrized by free states chosen as for matrix dynamics, from
//! the kernel of `[∂f_d/∂x + ∂(g_d u)/∂x − I, g_d]` at a base equilibrium
//! (the first named fixed point, else the origin). At each grid point the
//! free states are fixed and the others, with the inputs, solved by Newton's
//! method, started from the nearest grid point already solved (continuation
//! along the grid's rows and columns) or the base. A point where the
//! Newton matrix is singular or Newton does not converge is skipped and
//! reported, as is one without an admissible input (`auto.rs`).

use nalgebra::{DMatrix, DVector};

use crate::problem::ControlAffine;

/// Newton steps per grid point.
const NEWTON_STEPS: usize = 30;

/// Newton has converged when `‖f_d(x) + g_d(x)u − x‖∞ ≤ TOL·(1 + ‖x‖∞)`.
const TOL: f64 = 1e-13;

/// A Newton matrix whose smallest singular value is below this fraction of
/// its largest is singular: the manifold is not a graph over the free
/// states there (a fold), and the point is skipped.
const SINGULAR: f64 = 1e-10;

/// The map's residual `f_d(x) + g_d(x)u − x` and its Jacobian in `(x, u)`.
fn residual(map: &ControlAffine, x: &[f64], u: &[f64]) -> (DVector<f64>, DMatrix<f64>) {
    let (n, m) = (x.len(), u.len());
    let next = map.eval(x, u);
    let r = DVector::from_iterator(n, (0..n).map(|i| next[i] - x[i]));
    let mut j = DMatrix::zeros(n, n + m);
    for i in 0..n {
        for k in 0..n {
            let mut v = map.drift[i].derivative(k).eval(x);
            for (l, ul) in u.iter().enumerate() {
                v += map.input[i][l].derivative(k).eval(x) * ul;
            }
            j[(i, k)] = v - if i == k { 1.0 } else { 0.0 };
        }
        for l in 0..m {
            j[(i, n + l)] = map.input[i][l].eval(x);
        }
    }
    (r, j)
}

/// The free states at the base equilibrium `(x, u)`: the states that
/// parametrize the state part of the residual Jacobian's kernel, those
/// along which it extends most (`super::equilibria::pivots`). `None` if the
/// kernel cannot be computed.
pub(super) fn free_states(map: &ControlAffine, x: &[f64], u: &[f64]) -> Option<Vec<usize>> {
    let n = x.len();
    let (_, j) = residual(map, x, u);
    let gram = j.transpose() * &j;
    let scale = gram.amax().max(f64::MIN_POSITIVE);
    let eig = nalgebra::SymmetricEigen::try_new(gram, f64::EPSILON, 10_000)?;
    let kernel: Vec<usize> = (0..eig.eigenvalues.len())
        .filter(|&k| eig.eigenvalues[k].abs() <= 1e-10 * scale)
        .collect();
    let mut basis = DMatrix::zeros(n, kernel.len());
    for (col, &k) in kernel.iter().enumerate() {
        for i in 0..n {
            basis[(i, col)] = eig.eigenvectors[(i, k)];
        }
    }
    Some(super::equilibria::pivots(&basis))
}

/// Why a grid point has no equilibrium.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum NoPoint {
    /// The Newton matrix is singular.
    Singular,
    /// Newton did not converge.
    NoConvergence,
}

impl NoPoint {
    /// For reports.
    pub(super) fn describe(self) -> &'static str {
        match self {
            NoPoint::Singular => {
                "the equilibrium manifold is not a graph over the free states here (singular Jacobian)"
            }
            NoPoint::NoConvergence => "Newton's method found no equilibrium here",
        }
    }
}

/// The equilibrium `(x, u)` whose free states are `theta`, by Newton from
/// `(x0, u0)`.
pub(super) fn solve(
    map: &ControlAffine,
    free: &[usize],
    theta: &[f64],
    x0: &[f64],
    u0: &[f64],
) -> Result<(Vec<f64>, Vec<f64>), NoPoint> {
    let (n, m) = (x0.len(), u0.len());
    let (mut x, mut u) = (x0.to_vec(), u0.to_vec());
    for (&i, &t) in free.iter().zip(theta) {
        x[i] = t;
    }
    // The unknowns: the dependent states, then the inputs.
    let dep: Vec<usize> = (0..n + m)
        .filter(|k| *k >= n || !free.contains(k))
        .collect();
    for _ in 0..NEWTON_STEPS {
        let (r, j) = residual(map, &x, &u);
        let size = x.iter().fold(1.0f64, |a, v| a.max(v.abs()));
        if !r.iter().all(|v| v.is_finite()) {
            return Err(NoPoint::NoConvergence);
        }
        if r.amax() <= TOL * size {
            return Ok((x, u));
        }
        let mut jd = DMatrix::zeros(n, dep.len());
        for (c, &k) in dep.iter().enumerate() {
            jd.set_column(c, &j.column(k));
        }
        let svd = jd
            .try_svd(true, true, f64::EPSILON, 10_000)
            .ok_or(NoPoint::Singular)?;
        let (hi, lo) = (svd.singular_values.max(), svd.singular_values.min());
        // NaN singular values count as singular too.
        let regular = lo > SINGULAR * hi;
        if dep.len() != n || !regular {
            return Err(NoPoint::Singular);
        }
        let step = svd.solve(&(-r), 0.0).map_err(|_| NoPoint::Singular)?;
        for (c, &k) in dep.iter().enumerate() {
            if k < n {
                x[k] += step[c];
            } else {
                u[k - n] += step[c];
            }
        }
    }
    Err(NoPoint::NoConvergence)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::poly::Polynomial;

    /// `x1⁺ = x1 + h(x1 + u)`, `x2⁺ = x2 + h(−x1 + x2/2 + x2³)`: the
    /// equilibria are `u = −x1`, `x1 = x2/2 + x2³`, a curve through the
    /// origin with the first state free.
    fn plant() -> ControlAffine {
        let h = 0.01;
        let (x1, x2) = (Polynomial::var(2, 0), Polynomial::var(2, 1));
        let f1 = x1.add(&x1.scale(h));
        let f2 = x2
            .add(&x1.scale(-h))
            .add(&x2.scale(0.5 * h))
            .add(&x2.pow(3).scale(h));
        ControlAffine {
            drift: vec![f1, f2],
            input: vec![vec![Polynomial::constant(2, h)], vec![Polynomial::zero(2)]],
        }
    }

    #[test]
    fn newton_lands_on_the_curve() {
        let map = plant();
        let free = free_states(&map, &[0.0, 0.0], &[0.0]).unwrap();
        // The tangent at the origin is (1, 2): the curve extends most along
        // x2, which parametrizes it.
        assert_eq!(free, vec![1], "the second state parametrizes the curve");
        let (x, u) = solve(&map, &free, &[0.3], &[0.0, 0.0], &[0.0]).unwrap();
        // x2 = 0.3 exactly; x1 = x2/2 + x2³ = 0.177.
        assert_eq!(x[1], 0.3);
        assert!((x[0] - 0.177).abs() <= 1e-12, "{x:?}");
        assert!((u[0] + 0.177).abs() <= 1e-12, "{u:?}");
    }

    /// `x1⁺ = x1 + h u`, `x2⁺ = x2 + h(x1 − x2²)`: equilibria `u = 0`,
    /// `x1 = x2²`, a fold at the origin over the free state `x1`. Newton's
    /// matrix in `(x2, u)` is singular at `x2 = 0`, and for `x1 < 0` there
    /// is no equilibrium.
    #[test]
    fn a_fold_and_an_empty_fibre_are_reported() {
        let h = 0.1;
        let (x1, x2) = (Polynomial::var(2, 0), Polynomial::var(2, 1));
        let map = ControlAffine {
            drift: vec![x1.clone(), x2.add(&x1.scale(h)).sub(&x2.pow(2).scale(h))],
            input: vec![vec![Polynomial::constant(2, h)], vec![Polynomial::zero(2)]],
        };
        let free = free_states(&map, &[1.0, 1.0], &[0.0]).unwrap();
        assert_eq!(free, vec![0]);
        assert_eq!(
            solve(&map, &free, &[0.0], &[0.0, 0.0], &[1.0]),
            Err(NoPoint::Singular)
        );
        assert!(solve(&map, &free, &[-0.1], &[0.0, 0.5], &[0.0]).is_err());
        let (x, _) = solve(&map, &free, &[0.25], &[0.0, 1.0], &[0.0]).unwrap();
        assert!((x[1] - 0.5).abs() <= 1e-12, "{x:?}");
    }
}

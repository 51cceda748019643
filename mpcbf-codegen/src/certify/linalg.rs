//! Eigenvalue helpers that never panic (a failed decomposition reads as NaN,
//! which every comparison treats as "not verified"), and the LQR gain the
//! tubes use.

use nalgebra::DMatrix;

/// The smallest eigenvalue of the symmetric part of `m`.
pub fn min_eig(m: &DMatrix<f64>) -> f64 {
    eigs(m).map(|e| e.min()).unwrap_or(f64::NAN)
}

/// The largest eigenvalue of the symmetric part of `m`.
pub fn max_eig(m: &DMatrix<f64>) -> f64 {
    eigs(m).map(|e| e.max()).unwrap_or(f64::NAN)
}

fn eigs(m: &DMatrix<f64>) -> Option<nalgebra::DVector<f64>> {
    if m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let s = (m + m.transpose()) * 0.5;
    nalgebra::SymmetricEigen::try_new(s, f64::EPSILON, 10_000).map(|e| e.eigenvalues)
}

/// The inverse of a symmetric positive definite matrix through Cholesky,
/// symmetrized; `None` if it is not positive definite.
pub fn spd_inverse(m: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let c = nalgebra::Cholesky::new((m + m.transpose()) * 0.5)?;
    let inv = c.inverse();
    Some((&inv + inv.transpose()) * 0.5)
}

/// The spectral radius of a square matrix.
pub fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    nalgebra::Schur::try_new(a.clone(), f64::EPSILON, 10_000)
        .map(|s| {
            s.complex_eigenvalues()
                .iter()
                .map(|l| nalgebra::ComplexField::modulus(*l))
                .fold(0.0, f64::max)
        })
        .unwrap_or(f64::INFINITY)
}

/// The infinite-horizon LQR gain `K` (`u = K x`) of `(A, B, Q, R)` by
/// Riccati iteration, if it converges to a stabilizing gain. A ridge of
/// 1e-9 keeps `R` invertible when the spec's input weight is zero.
pub fn lqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let nu = b.ncols();
    let r = r + DMatrix::identity(nu, nu) * 1e-9;
    let mut p = q.clone();
    for _ in 0..100_000 {
        let btp = b.transpose() * &p;
        let s = &r + &btp * b;
        let k = s.clone().cholesky()?.solve(&(&btp * a));
        let next = q + a.transpose() * &p * a - a.transpose() * &p * b * &k;
        let next = (&next + next.transpose()) * 0.5;
        let change = (&next - &p).amax();
        p = next;
        if change <= 1e-12 * p.amax().max(1.0) {
            let gain = -k;
            return (spectral_radius(&(a + b * &gain)) < 1.0 - 1e-9).then_some(gain);
        }
    }
    None
}

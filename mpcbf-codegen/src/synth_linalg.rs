//! Eigenvalue helpers that never panic: a failed decomposition reads as NaN,
//! which every comparison treats as "not verified".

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

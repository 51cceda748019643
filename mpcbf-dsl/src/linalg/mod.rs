//! The small amount of dense linear algebra validation needs:
//! discretization, equilibrium inputs and semidefiniteness checks.
//! Every routine returns `None` instead of panicking on bad numerics.

use nalgebra::{DMatrix, DVector};

use crate::problem::Affine;

mod expm;

pub use expm::expm;

/// Zero-order-hold discretization of `ẋ = A x + B u + c` with sample time
/// `dt`, through the exponential of the augmented matrix
/// `[[A, B, c], [0, 0, 0]]·dt`, which yields `A_d`, `B_d` and `c_d` at once.
pub fn zoh(model: &Affine, dt: f64) -> Option<Affine> {
    let n = model.a.nrows();
    let m = model.b.ncols();
    let mut aug = DMatrix::<f64>::zeros(n + m + 1, n + m + 1);
    aug.view_mut((0, 0), (n, n)).copy_from(&model.a);
    aug.view_mut((0, n), (n, m)).copy_from(&model.b);
    for i in 0..n {
        aug[(i, n + m)] = model.c[i];
    }
    aug *= dt;
    // The scaling-and-squaring exponential squares once per doubling of the
    // norm; a norm this large overflows long before it is useful.
    let norm = aug.norm();
    if !norm.is_finite() || norm >= 1e6 {
        return None;
    }
    let e = expm(&aug)?;
    Some(Affine {
        a: e.view((0, 0), (n, n)).into_owned(),
        b: e.view((0, n), (n, m)).into_owned(),
        c: (0..n).map(|i| e[(i, n + m)]).collect(),
    })
}

/// Forward-Euler discretization: `A_d = I + dt A`, `B_d = dt B`, `c_d = dt c`.
pub fn euler(model: &Affine, dt: f64) -> Affine {
    let n = model.a.nrows();
    Affine {
        a: DMatrix::identity(n, n) + &model.a * dt,
        b: &model.b * dt,
        c: model.c.iter().map(|v| v * dt).collect(),
    }
}

/// The least-norm `u` with `B u ≈ x − A x − c` (a discrete-time
/// equilibrium), and the residual `‖A x + B u + c − x‖∞`.
pub fn equilibrium_input(d: &Affine, x: &[f64]) -> Option<(Vec<f64>, f64)> {
    let xv = DVector::from_column_slice(x);
    let rhs = &xv - &d.a * &xv - DVector::from_column_slice(&d.c);
    let svd = d.b.clone().try_svd(true, true, f64::EPSILON, 10_000)?;
    let tol = svd.singular_values.max() * 1e-12 * d.b.nrows().max(d.b.ncols()) as f64;
    let u = svd.solve(&rhs, tol).ok()?;
    let r = &d.a * &xv + &d.b * &u + DVector::from_column_slice(&d.c) - &xv;
    let res = r.amax();
    if !res.is_finite() || u.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some((u.iter().copied().collect(), res))
}

/// The scale against which an equilibrium residual is judged: the size of
/// the terms that had to cancel.
pub fn residual_scale(d: &Affine, x: &[f64], u: &[f64]) -> f64 {
    let n = d.a.nrows();
    let xv = DVector::from_column_slice(x);
    let a_minus_i = &d.a - DMatrix::identity(n, n);
    let ax = (a_minus_i * &xv).amax();
    let bu = (&d.b * DVector::from_column_slice(u)).amax();
    let c = d.c.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    ax.max(bu).max(c)
}

/// Whether `w` is symmetric, to a relative tolerance of 1e-12.
pub fn is_symmetric(w: &DMatrix<f64>) -> bool {
    let scale = w.amax().max(f64::MIN_POSITIVE);
    (w - w.transpose()).amax() <= 1e-12 * scale
}

/// The largest modulus of the eigenvalues of a square matrix (`None` if
/// they cannot be computed, or for a non-finite matrix).
///
/// The Schur iteration runs on `A / max|aᵢⱼ|` with an iteration cap: an
/// uncapped iteration on entries near `f64::MAX` never ends (nalgebra's
/// `Schur::new` has no cap), and the scaling keeps such entries finite.
pub fn spectral_radius(a: &DMatrix<f64>) -> Option<f64> {
    if !a.is_square() || a.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let scale = a.amax();
    if scale == 0.0 {
        return Some(0.0);
    }
    let schur = nalgebra::Schur::try_new(a / scale, f64::EPSILON, 10_000)?;
    let r = schur
        .complex_eigenvalues()
        .iter()
        .map(|l| nalgebra::ComplexField::modulus(*l))
        .fold(0.0, f64::max)
        * scale;
    r.is_finite().then_some(r)
}

/// The smallest eigenvalue of a symmetric matrix.
pub fn min_eigenvalue(w: &DMatrix<f64>) -> Option<f64> {
    if w.is_empty() {
        return Some(0.0);
    }
    let sym = (w + w.transpose()) * 0.5;
    let eig = nalgebra::SymmetricEigen::try_new(sym, f64::EPSILON, 10_000)?;
    Some(eig.eigenvalues.min())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spectral_radius_ends_on_extreme_entries() {
        // A rotation-like block with |λ| = 2 and a diagonal entry of -3.
        let a = DMatrix::from_row_slice(3, 3, &[0.0, -2.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, -3.0]);
        let r = spectral_radius(&a).unwrap();
        assert!((r - 3.0).abs() <= 1e-12, "{r}");
        assert_eq!(spectral_radius(&DMatrix::zeros(2, 2)), Some(0.0));
        // Found by the fuzzer: an uncapped Schur iteration never ends on it.
        // Capped and scaled, it ends with an answer or with none.
        let tiny = -1e-320;
        let big = f64::MAX;
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                tiny, 1.0, 1.0, tiny, 0.0, -10.0, 3.3, -10.0, 0.0, big, 1e308, -7.5, 1.0, tiny,
                big, 1.0,
            ],
        );
        if let Some(r) = spectral_radius(&a) {
            assert!(r.is_finite() && r > 0.0);
        }
    }

    #[test]
    fn zoh_of_integrator_is_exact() {
        // ẋ = u: A_d = 1, B_d = dt.
        let m = Affine {
            a: DMatrix::zeros(1, 1),
            b: DMatrix::from_element(1, 1, 1.0),
            c: vec![0.0],
        };
        let d = zoh(&m, 0.1).unwrap();
        assert!((d.a[(0, 0)] - 1.0).abs() <= 1e-15);
        assert!((d.b[(0, 0)] - 0.1).abs() <= 1e-15);
    }

    #[test]
    fn zoh_of_decay_matches_closed_form() {
        // ẋ = -2x + u + 3: A_d = e^{-2dt}, B_d = (1 - e^{-2dt})/2, c_d = 3 B_d.
        let m = Affine {
            a: DMatrix::from_element(1, 1, -2.0),
            b: DMatrix::from_element(1, 1, 1.0),
            c: vec![3.0],
        };
        let dt = 0.05;
        let d = zoh(&m, dt).unwrap();
        let ad = (-2.0 * dt).exp();
        let bd = (1.0 - ad) / 2.0;
        assert!((d.a[(0, 0)] - ad).abs() <= 1e-14);
        assert!((d.b[(0, 0)] - bd).abs() <= 1e-14);
        assert!((d.c[0] - 3.0 * bd).abs() <= 1e-14);
    }

    #[test]
    fn equilibrium_of_linear2d_outer_point_is_on_the_bound() {
        let a = DMatrix::from_row_slice(2, 2, &[-1.5, 0.5, 1.0, -2.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let d = zoh(
            &Affine {
                a,
                b,
                c: vec![0.0, 0.0],
            },
            0.01,
        )
        .unwrap();
        let (u, res) = equilibrium_input(&d, &[0.2, 0.6]).unwrap();
        assert!((u[0] - 1.0).abs() <= 1e-9, "u = {u:?}");
        assert!(res <= 1e-15, "residual {res}");
    }
}

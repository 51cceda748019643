//! The rows a subproblem names constant (`Stages::constant_row`: affine
//! safe-set constraints, tangent halfspaces, input rows) have the same
//! gradient at every iterate, and an evaluation that leaves them alone
//! (`refresh` false) gives exactly what a full one gives. The solver relies
//! on both: it writes and scans those rows once per solve.
//!
//! Exact comparisons (tolerance 0): the skipped rows must be the very bits
//! a full evaluation writes.

use mpcbf_runtime::Model;
use mpcbf_runtime::ipm::Stages;
use mpcbf_runtime::subproblem::{self, Costs, Subproblem, xi_len};
use mpcbf_tests::generated;
use rand::Rng;

/// Random values in `[-2, 2]`, which leave every spec's safe set: the
/// property holds at any iterate, not only feasible ones.
fn random(rng: &mut impl Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-2.0..2.0)).collect()
}

/// Checks every stage of `m`'s subproblem for its first set at 20 pairs of
/// random iterates; returns how many constant rows a stage had in all.
fn check<M: Model>(m: &M) -> usize {
    let d = m.dims();
    let (nx, nu, n, ns) = (d.nx, d.nu, d.horizon, d.n_safe);
    let (nxi, nw) = (xi_len(d), xi_len(d) + nu);
    let mut rng = mpcbf_sim::region::rng(17);
    let (mut codes, mut aff_a, mut aff_b) = (vec![0.0; ns], vec![0.0; ns * nx], vec![0.0; ns]);
    let (mut hess_c, mut x0, mut g) = (vec![0.0; ns * nx * nx], vec![0.0; nx], vec![0.0; ns]);
    subproblem::classify(
        m,
        &mut codes,
        &mut aff_a,
        &mut aff_b,
        &mut hess_c,
        &mut x0,
        &mut g,
    );
    let (lin_a, lin_b) = (random(&mut rng, n * ns * nx), random(&mut rng, n * ns));
    let (mut q, mut mm, mut r) = (
        vec![0.0; 3 * nxi * nxi],
        vec![0.0; 2 * nxi * nu],
        vec![0.0; 2 * nu * nu],
    );
    let (mut qv, mut rv) = (vec![0.0; 3 * nxi], vec![0.0; n * nu]);
    let costs = Costs {
        q: &mut q,
        m: &mut mm,
        r: &mut r,
        qv: &mut qv,
        rv: &mut rv,
        constant: 0.0,
    };
    let (mut gs, mut grad, mut hess) = (vec![0.0; ns], vec![0.0; nx], vec![0.0; nx * nx]);
    let (mut t1, mut t2) = (vec![0.0; nx], vec![0.0; nx]);
    let mut sp = Subproblem {
        model: m,
        d,
        set: 0,
        costs: &costs,
        safe_margin: 1e-6,
        terminal_margin: 1e-5,
        lin_a: &lin_a,
        lin_b: &lin_b,
        tight: &[],
        row_tight: &[],
        class: &codes,
        aff_a: &aff_a,
        aff_b: &aff_b,
        hess_c: &hess_c,
        curved: subproblem::curved(&codes),
        g: &mut gs,
        grad: &mut grad,
        hess: &mut hess,
        t1: &mut t1,
        t2: &mut t2,
    };
    let mut constant = 0;
    for k in 0..=n {
        let rows = sp.count(k);
        let nuk = if k < n { nu } else { 0 };
        constant += (0..rows).filter(|&i| sp.constant_row(k, i)).count();
        for _ in 0..20 {
            let (x1, u1) = (random(&mut rng, nxi), random(&mut rng, nuk));
            let (x2, u2) = (random(&mut rng, nxi), random(&mut rng, nuk));
            let (mut c1, mut j1) = (vec![0.0; rows], vec![0.0; rows * nw]);
            let (mut c2, mut j2) = (vec![0.0; rows], vec![0.0; rows * nw]);
            sp.eval(k, &x1, &u1, &mut c1, &mut j1, true);
            sp.eval(k, &x2, &u2, &mut c2, &mut j2, true);
            // Leaving the constant rows as the first iterate wrote them.
            let (mut c3, mut j3) = (vec![f64::NAN; rows], j1.clone());
            sp.eval(k, &x2, &u2, &mut c3, &mut j3, false);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&c3), bits(&c2), "stage {k}: values");
            assert_eq!(bits(&j3), bits(&j2), "stage {k}: Jacobian");
            for i in (0..rows).filter(|&i| sp.constant_row(k, i)) {
                assert_eq!(
                    bits(&j1[i * nw..(i + 1) * nw]),
                    bits(&j2[i * nw..(i + 1) * nw]),
                    "stage {k}, row {i} is named constant but its gradient moved"
                );
            }
        }
    }
    constant
}

#[test]
fn constant_rows_keep_their_gradient_and_may_be_skipped() {
    // Each spec's count of constant rows over all stages, so that a
    // classification that names none (and skips nothing) fails too:
    // linear2d's two obstacles are tangent halfspaces at stages 1…N, the
    // quadrotor's box is affine, the double integrator has both.
    let counts = [
        ("linear2d", check(&generated::linear2d::Linear2d)),
        (
            "double_integrator",
            check(&generated::double_integrator::DoubleIntegrator),
        ),
        ("quadrotor", check(&generated::quadrotor::Quadrotor)),
        (
            "superellipse",
            check(&generated::superellipse::Superellipse),
        ),
        ("van_der_pol", check(&generated::van_der_pol::VanDerPol)),
        ("rigid_body", check(&generated::rigid_body::RigidBody)),
        ("maze", check(&generated::maze::Maze)),
    ];
    for (name, n) in counts {
        println!("{name}: {n} constant rows");
    }
    let of = |name: &str| counts.iter().find(|c| c.0 == name).map(|c| c.1);
    assert_eq!(of("linear2d"), Some(2 * 10), "two obstacles × N = 10");
    assert!(of("quadrotor").unwrap() >= 480, "the quadrotor's state box");
    assert!(of("double_integrator").unwrap() > 0);
}

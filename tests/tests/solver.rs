//! The solver generated per spec against the generic one
//! (`mpcbf_runtime::ipm::Kernels`, docs/runtime.md "The generated solver").
//!
//! Every committed spec's scenarios run in closed loop twice: once on the
//! generated model, whose controller solves with the written-out kernels,
//! and once on the same model behind [`Reference`], whose controller runs
//! the generic products. The statuses must be equal and the inputs within
//! 1e-9 relative at every step.
//!
//! Why they may differ at all: each kernel adds the generic code's terms in
//! its order, so the two agree to the bit except where the generic code
//! adds an exact zero the kernel leaves out, which can flip the sign of a
//! zero. Signed zeros compare equal and give equal sums afterwards, so the
//! loops are expected to be identical (the test reports the largest
//! difference it saw); 1e-9 is the bound, far below the controller's
//! margins.
//!
//! Default size: every scenario in full, except the quadrotor (12 states,
//! slow in the unoptimized test profile), capped at 40 steps;
//! `MPCBF_SOLVER_STEPS=full` runs it in full too.

use mpcbf_dsl::problem::Mode;
use mpcbf_runtime::{Controller, Model, Settings, workspace_len};
use mpcbf_tests::{Reference, generated, root};

/// Relative tolerance on every input.
const TOL: f64 = 1e-9;

/// Runs every scenario of `specs/{name}.mpcbf` on `m` and on `Reference(m)`;
/// returns the largest relative difference of an input and the steps run.
fn closed_loops<M: Model + Copy>(name: &str, m: M, cap: Option<usize>) -> (f64, usize) {
    let p = mpcbf_codegen::load(&root().join(format!("specs/{name}.mpcbf"))).unwrap();
    let d = m.dims();
    let settings = Settings::default();
    let (mut b1, mut b2) = (vec![0.0; workspace_len(d)], vec![0.0; workspace_len(d)]);
    let mut c1 = Controller::new(m, &mut b1, settings).unwrap();
    let mut c2 = Controller::new(Reference(m), &mut b2, settings).unwrap();
    assert!(
        c1.solver_written() != d.nonlinear,
        "{name}: the generated controller's solver is written out exactly for affine dynamics"
    );
    assert!(!c2.solver_written(), "{name}: the reference is generic");
    let (mut worst, mut steps) = (0.0f64, 0);
    for sc in &p.scenarios {
        c1.reset();
        c2.reset();
        let (mut x, mut next) = (sc.x0.clone(), vec![0.0; d.nx]);
        let (mut u1, mut u2) = (vec![0.0; d.nu], vec![0.0; d.nu]);
        let n = cap.map_or(sc.steps, |c| c.min(sc.steps));
        for k in 0..n {
            let (s1, s2) = match (&sc.mode, &sc.reference_input) {
                (Mode::Filter, Some(r)) => (c1.filter(&x, r, &mut u1), c2.filter(&x, r, &mut u2)),
                _ => (c1.step(&x, &mut u1), c2.step(&x, &mut u2)),
            };
            assert_eq!(s1, s2, "{name}/{}: step {k} at {x:?}", sc.name);
            for (a, b) in u1.iter().zip(&u2) {
                let rel = (a - b).abs() / a.abs().max(b.abs()).max(1.0);
                worst = worst.max(rel);
                assert!(
                    rel <= TOL,
                    "{name}/{}: step {k}: inputs {u1:?} vs {u2:?}",
                    sc.name
                );
            }
            assert_eq!(
                c1.last_work(),
                c2.last_work(),
                "{name}/{}: step {k}",
                sc.name
            );
            m.step(&x, &u1, &mut next);
            std::mem::swap(&mut x, &mut next);
            steps += 1;
        }
    }
    assert!(steps > 0, "{name}: no scenario ran");
    (worst, steps)
}

#[test]
fn generated_and_generic_solvers_give_the_same_closed_loops() {
    let full = std::env::var("MPCBF_SOLVER_STEPS").is_ok_and(|v| v == "full");
    let quad_cap = (!full).then_some(40);
    let runs = [
        (
            "linear2d",
            closed_loops("linear2d", generated::linear2d::Linear2d, None),
        ),
        (
            "linear2d_robust",
            closed_loops(
                "linear2d_robust",
                generated::linear2d_robust::Linear2dRobust,
                None,
            ),
        ),
        (
            "double_integrator",
            closed_loops(
                "double_integrator",
                generated::double_integrator::DoubleIntegrator,
                None,
            ),
        ),
        (
            "double_integrator_auto",
            closed_loops(
                "double_integrator_auto",
                generated::double_integrator_auto::DoubleIntegratorAuto,
                None,
            ),
        ),
        (
            "double_integrator_robust",
            closed_loops(
                "double_integrator_robust",
                generated::double_integrator_robust::DoubleIntegratorRobust,
                None,
            ),
        ),
        ("maze", closed_loops("maze", generated::maze::Maze, None)),
        (
            "superellipse",
            closed_loops("superellipse", generated::superellipse::Superellipse, None),
        ),
        (
            "quadrotor",
            closed_loops("quadrotor", generated::quadrotor::Quadrotor, quad_cap),
        ),
        // Polynomial dynamics keep the generic products on both sides; the
        // loops still run, to hold `solver_written` to false for them.
        (
            "van_der_pol",
            closed_loops("van_der_pol", generated::van_der_pol::VanDerPol, Some(20)),
        ),
    ];
    for (name, (worst, steps)) in runs {
        eprintln!("{name}: {steps} steps, largest relative input difference {worst:e}");
    }
}

/// Each kernel against the products written plainly from the model's
/// matrices (and the curvature against the model's Hessians), on random data: a wrong literal, index or order of operands
/// would show here even where a closed loop happens not to reach it.
/// Tolerance 1e-12 relative to the terms' magnitudes (the plain products
/// add the same terms, possibly in another order).
#[test]
fn kernels_are_the_products_they_name() {
    // linear2d's disc is concave with a constant Hessian; the double
    // integrator's and the quadrotor's concave rows are affine (no
    // curvature), the superellipse's quartic has a Hessian that varies.
    check_kernels::<generated::linear2d::Linear2dKernels, _>(generated::linear2d::Linear2d, true);
    check_kernels::<generated::double_integrator::DoubleIntegratorKernels, _>(
        generated::double_integrator::DoubleIntegrator,
        false,
    );
    check_kernels::<generated::quadrotor::QuadrotorKernels, _>(
        generated::quadrotor::Quadrotor,
        false,
    );
    check_kernels::<generated::superellipse::SuperellipseKernels, _>(
        generated::superellipse::Superellipse,
        false,
    );
}

fn check_kernels<K: mpcbf_runtime::ipm::Kernels, M: Model>(m: M, curved: bool) {
    let d = m.dims();
    let (nx, nu) = (d.nx, d.nu);
    let xi = nx + if d.rate { nu } else { 0 };
    // Ā, B̄, c̄ as the controller builds them.
    let mut a = vec![0.0; xi * xi];
    let mut b = vec![0.0; xi * nu];
    let mut c = vec![0.0; xi];
    for i in 0..nx {
        for j in 0..nx {
            a[i * xi + j] = m.a()[i * nx + j];
        }
        for j in 0..nu {
            b[i * nu + j] = m.b()[i * nu + j];
        }
        c[i] = m.c()[i];
    }
    if d.rate {
        for j in 0..nu {
            b[(nx + j) * nu + j] = 1.0;
        }
    }
    assert!(K::WRITTEN && K::matches(&a, &b, &c));
    let mut other = a.clone();
    other[0] += 1e-3;
    assert!(
        !K::matches(&other, &b, &c),
        "a changed entry must not match"
    );
    assert!(
        !K::matches(&a[1..], &b, &c),
        "a shorter matrix must not match"
    );

    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = |len: usize| -> Vec<f64> {
        (0..len)
            .map(|_| {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
            })
            .collect()
    };
    let close = |got: &[f64], want: &[f64], scale: f64, what: &str| {
        assert_eq!(got.len(), want.len(), "{what}");
        for (g, w) in got.iter().zip(want) {
            assert!(
                (g - w).abs() <= 1e-12 * scale,
                "{what}: {got:?} vs {want:?}"
            );
        }
    };
    // Matrix helpers, row-major.
    let mul = |p: &[f64], r: usize, k: usize, q: &[f64], cols: usize| -> Vec<f64> {
        let mut o = vec![0.0; r * cols];
        for i in 0..r {
            for j in 0..cols {
                o[i * cols + j] = (0..k).map(|l| p[i * k + l] * q[l * cols + j]).sum();
            }
        }
        o
    };
    let tr = |p: &[f64], r: usize, cols: usize| -> Vec<f64> {
        let mut o = vec![0.0; r * cols];
        for i in 0..r {
            for j in 0..cols {
                o[j * r + i] = p[i * cols + j];
            }
        }
        o
    };
    for _ in 0..20 {
        let (x, u) = (rnd(xi), rnd(nu));
        let scale = 1.0 + a.iter().chain(&b).map(|v| v.abs()).sum::<f64>();
        let mut next = vec![0.0; xi];
        assert!(K::rollout(&x, &u, &mut next));
        let ax = mul(&a, xi, xi, &x, 1);
        let bu = mul(&b, xi, nu, &u, 1);
        let want: Vec<f64> = (0..xi).map(|i| c[i] + ax[i] + bu[i]).collect();
        close(&next, &want, scale, "rollout");
        assert!(K::forward(&x, &u, &mut next));
        let want: Vec<f64> = (0..xi).map(|i| ax[i] + bu[i]).collect();
        close(&next, &want, scale, "forward");
        let (g, lam) = (rnd(xi), rnd(xi));
        let mut out = vec![0.0; nu];
        assert!(K::adjoint_u(&g[..nu], &lam, &mut out));
        let btl = mul(&tr(&b, xi, nu), nu, xi, &lam, 1);
        let want: Vec<f64> = (0..nu).map(|j| g[j] + btl[j]).collect();
        close(&out, &want, scale, "adjoint_u");
        let mut out = vec![0.0; xi];
        assert!(K::adjoint_x(&g, &lam, &mut out));
        let atl = mul(&tr(&a, xi, xi), xi, xi, &lam, 1);
        let want: Vec<f64> = (0..xi).map(|j| g[j] + atl[j]).collect();
        close(&out, &want, scale, "adjoint_x");
        // A symmetric P.
        let r = rnd(xi * xi);
        let pm: Vec<f64> = (0..xi * xi)
            .map(|k| r[k] + r[(k % xi) * xi + k / xi])
            .collect();
        let (mut pa, mut pb) = (vec![0.0; xi * xi], vec![0.0; xi * nu]);
        assert!(K::pa_pb(&pm, &mut pa, &mut pb));
        let scale = scale * (1.0 + pm.iter().map(|v| v.abs()).sum::<f64>());
        close(&pa, &mul(&pm, xi, xi, &a, xi), scale, "P A");
        close(&pb, &mul(&pm, xi, xi, &b, nu), scale, "P B");
        let (rt, mt) = (rnd(nu * nu), rnd(xi * nu));
        let (mut ruu, mut rux) = (vec![0.0; nu * nu], vec![0.0; nu * xi]);
        assert!(K::ruu_rux(&rt, &mt, &pb, &pa, &mut ruu, &mut rux));
        let bt = tr(&b, xi, nu);
        let btpb = mul(&bt, nu, xi, &pb, nu);
        let btpa = mul(&bt, nu, xi, &pa, xi);
        let mtt = tr(&mt, xi, nu);
        let want: Vec<f64> = (0..nu * nu).map(|k| rt[k] + btpb[k]).collect();
        let scale = scale * scale;
        close(&ruu, &want, scale, "R + BᵀPB");
        let want: Vec<f64> = (0..nu * xi).map(|k| mtt[k] + btpa[k]).collect();
        close(&rux, &want, scale, "Mᵀ + BᵀPA");
        let pn0 = rnd(xi * xi);
        let mut pn = pn0.clone();
        assert!(K::add_apa(&pa, &mut pn));
        let apa = mul(&tr(&a, xi, xi), xi, xi, &pa, xi);
        let want: Vec<f64> = (0..xi * xi).map(|k| pn0[k] + apa[k]).collect();
        close(&pn, &want, scale, "pn + AᵀPA");
        // Wrong lengths are refused, never read past.
        assert!(!K::rollout(&x[1..], &u, &mut next));
    }
    // The curvature correction, where written: −Σ w_i ∇²g_i over the
    // concave rows, from the model's own Hessians.
    let ns = d.n_safe;
    let w = rnd(ns);
    let h0 = rnd(xi * xi);
    let mut hxx = h0.clone();
    if K::add_curvature(&w, &mut hxx) {
        let mut want = h0.clone();
        let (mut h, zero) = (vec![0.0; nx * nx], vec![0.0; nx]);
        for (i, wi) in w.iter().enumerate() {
            if m.safe_kind(i) != mpcbf_runtime::SafeKind::Concave {
                continue;
            }
            m.safe_hessian(i, &zero, &mut h);
            for a in 0..nx {
                for b in 0..nx {
                    want[a * xi + b] -= wi * h[a * nx + b];
                }
            }
        }
        close(&hxx, &want, 1.0, "curvature");
        assert!(!K::add_curvature(&w[1..], &mut hxx), "a short w is refused");
    }
    assert_eq!(
        K::add_curvature(&w, &mut hxx),
        curved,
        "the curvature is written exactly when some concave row has a constant, nonzero Hessian"
    );
}

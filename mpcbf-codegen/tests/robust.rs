//! Robust certificates and the tube (docs/robust.md): the tables against
//! closed forms, and tampered certificates refused for the right reason.

use std::path::{Path, PathBuf};

use mpcbf_codegen::certify::certificate::Certificate;
use mpcbf_codegen::certify::tube::Tube;
use mpcbf_codegen::certify::verify::{Condition, verify};
use nalgebra::DMatrix;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the crate sits in the workspace")
        .to_path_buf()
}

fn load(name: &str) -> (mpcbf_dsl::Problem, Certificate) {
    let spec = root().join(format!("specs/{name}.mpcbf"));
    let p = mpcbf_dsl::compile(&std::fs::read_to_string(&spec).unwrap(), name).unwrap();
    let cert = mpcbf_codegen::certify::certificate::read(
        &mpcbf_codegen::certify::certificate::path_for(&spec),
    )
    .unwrap();
    (p, cert)
}

/// The conditions `c` is refused for, in order.
fn refusals(p: &mpcbf_dsl::Problem, c: Certificate) -> Vec<Condition> {
    verify(p, c)
        .expect_err("must be refused")
        .into_iter()
        .map(|f| f.condition)
        .collect()
}

/// linear2d is Schur stable, so the tube gain is zero and `Φ = A_d`:
/// `ē_1 = m`, `ē_2 = m + |A_d| m`, …, and for the unit disc (`H = −2I`)
/// `κ_k = ½ ē_kᵀ|H|ē_k = ‖ē_k‖²`. Inputs are not tightened (`K_t = 0`).
/// The tables are rounded outward (`linear_tube.rs`): at or above these
/// plain sums, by at most 1e-13 relative.
#[test]
fn the_tube_of_a_stable_system_is_its_open_loop_reach() {
    let (p, _) = load("linear2d_robust");
    let t = Tube::of(&p).unwrap().unwrap();
    assert!(t.gain.iter().all(|v| *v == 0.0));
    let a = p.discrete.a.abs();
    let m = nalgebra::DVector::from_column_slice(&t.half_width);
    assert_eq!(t.half_width, vec![5e-4, 5e-4]);
    let mut e: nalgebra::DVector<f64> = nalgebra::DVector::zeros(2);
    let mut power = DMatrix::identity(2, 2);
    for k in 0..=p.mpc.horizon {
        for l in 0..2 {
            // Rounded outward: never below the plain sum, and above it by
            // no more than the rounding bounds (tolerance 1e-13 relative).
            assert!(
                t.state[k][l] >= e[l] && t.state[k][l] - e[l] <= 1e-13 * e[l].max(1e-300),
                "ē_{k}"
            );
        }
        let disc = e.norm_squared();
        assert!(
            t.safe[k][0] >= disc && t.safe[k][0] - disc <= 1e-13 * disc.max(1e-300),
            "κ_{k}"
        );
        e += &power * &m;
        power = &a * power;
    }
    assert!(t.inputs.iter().flatten().all(|v| *v == 0.0));
}

/// The double integrator is not Schur stable: the tube gain is the LQR
/// gain, which stabilizes it, and the inputs are tightened more at every
/// stage.
#[test]
fn an_unstable_system_gets_a_stabilizing_tube_gain() {
    let (p, _) = load("double_integrator_robust");
    let t = Tube::of(&p).unwrap().unwrap();
    let phi = nalgebra::Schur::new(t.phi.clone());
    assert!(
        phi.complex_eigenvalues()
            .iter()
            .all(|l| nalgebra::ComplexField::modulus(*l) < 1.0)
    );
    for k in 1..t.inputs.len() {
        for i in 0..p.m() {
            assert!(t.inputs[k][i] > t.inputs[k - 1][i]);
        }
    }
}

/// The committed robust certificates verify, and say how robust they are.
#[test]
fn committed_robust_certificates_verify_with_robust_margins() {
    for name in [
        "linear2d_robust",
        "double_integrator_robust",
        "van_der_pol_robust",
        "van_der_pol_continuous",
    ] {
        let (p, cert) = load(name);
        let v = verify(&p, cert).unwrap();
        for f in v.facts() {
            let r = f.margins.robust.as_ref().expect("robust margins");
            assert!(r.backup > 0.0 && r.terminal > 0.0 && r.inflation > 0.0);
        }
    }
}

/// Tampering: a certificate for another disturbance box, a nominal
/// certificate for a robust spec, and a set shrunk so that the disturbance
/// pushes the local law out of it, are each refused for that reason.
#[test]
fn tampered_robust_certificates_are_refused_for_the_right_reason() {
    let (p, cert) = load("linear2d_robust");
    let conditions = |c: Certificate| refusals(&p, c);

    let mut other = cert.clone();
    other.disturbance.as_mut().unwrap().upper[0] = 1e-4;
    assert_eq!(conditions(other), vec![Condition::DisturbanceMismatch]);

    let mut nominal = cert.clone();
    nominal.disturbance = None;
    assert_eq!(conditions(nominal), vec![Condition::DisturbanceMismatch]);

    // Shrinking the origin's set tenfold (P × 100) leaves the contraction as
    // it was but makes the disturbance ten times larger in the set's norm.
    let mut small = cert.clone();
    let set = &mut small.sets[1];
    set.x_inv *= 100.0;
    set.x /= 100.0;
    let found = conditions(small);
    assert!(
        found.contains(&Condition::NotRobustlyInvariant),
        "{found:?}"
    );
    assert!(found.contains(&Condition::TerminalNotRobust), "{found:?}");
}

/// Every set of a robust polynomial certificate proves a level below 1
/// (docs/robust.md, "Polynomial dynamics"), and the continuous plant's
/// records its sampling gap.
#[test]
fn robust_polynomial_certificates_carry_their_levels() {
    for name in ["van_der_pol_robust", "van_der_pol_continuous"] {
        let (_, cert) = load(name);
        assert!(cert.sets.iter().all(|s| s.level.is_some_and(|l| l < 1.0)));
        assert_eq!(cert.sampling_gap.is_some(), name.ends_with("continuous"));
    }
}

/// The polynomial tube (`robust_poly`): its Jacobian bound `M` holds on
/// 2000 random `(x, u)` of the safe box and the input box (the bound is an
/// interval evaluation; the sample is a float evaluation, so a relative
/// 1e-12 covers the sample's own rounding), and is not vacuous (each
/// nonzero entry is reached to a half). Then the tube's claim itself: on
/// 300 random plans (random inputs within each stage's tightened bounds),
/// the plant disturbed at random vertices of `W` and corrected by the tube
/// gain stays within `ē_k` of the plan at every stage, while both stay in
/// the box where `M` holds (exact comparison, plus the same 1e-12).
#[test]
fn the_polynomial_tube_bounds_the_jacobian_and_the_error() {
    use rand::{Rng, SeedableRng};
    let (p, _) = load("van_der_pol_robust");
    let t = Tube::of(&p).unwrap().unwrap();
    let map = &p.polynomial.as_ref().unwrap().discrete;
    let (n, nu) = (p.n(), p.m());
    let bx = mpcbf_codegen::certify::interval::safe_box(&p.safe_set, n).unwrap();
    let (lo, hi) = (p.u_lower(), p.u_upper());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let jacobian = |x: &[f64], u: &[f64]| {
        DMatrix::from_fn(n, n, |i, k| {
            map.drift[i].derivative(k).eval(x)
                + (0..nu)
                    .map(|l| {
                        map.input[i][l].derivative(k).eval(x) * u[l]
                            + map.input[i][l].eval(x) * t.gain[(l, k)]
                    })
                    .sum::<f64>()
        })
    };
    let mut largest: DMatrix<f64> = DMatrix::zeros(n, n);
    for _ in 0..2000 {
        let x: Vec<f64> = bx.iter().map(|&(l, h)| rng.random_range(l..h)).collect();
        let u: Vec<f64> = (0..nu).map(|j| rng.random_range(lo[j]..hi[j])).collect();
        let j = jacobian(&x, &u);
        for (s, (b, l)) in j.iter().zip(t.phi.iter().zip(largest.iter_mut())) {
            assert!(s.abs() <= b * (1.0 + 1e-12), "|J| = {} > M = {b}", s.abs());
            *l = l.max(s.abs());
        }
    }
    for (l, b) in largest.iter().zip(t.phi.iter()) {
        assert!(
            *b == 0.0 || *l >= 0.5 * b,
            "M = {b} is vacuous: largest {l}"
        );
    }

    let inside = |x: &[f64]| x.iter().zip(&bx).all(|(x, (l, h))| l <= x && x <= h);
    let in_inputs = |u: &[f64]| (0..nu).all(|j| lo[j] <= u[j] && u[j] <= hi[j]);
    let mut checked = 0;
    for _ in 0..300 {
        let mut z: Vec<f64> = bx.iter().map(|&(l, h)| rng.random_range(l..h)).collect();
        while p.safe_margin(&z) < 0.0 {
            z = bx.iter().map(|&(l, h)| rng.random_range(l..h)).collect();
        }
        let mut x = z.clone();
        for k in 0..p.mpc.horizon {
            let v: Vec<f64> = (0..nu)
                .map(|j| rng.random_range(lo[j] + t.inputs[k][j]..hi[j] - t.inputs[k][j]))
                .collect();
            let u: Vec<f64> = (0..nu)
                .map(|j| v[j] + (0..n).map(|l| t.gain[(j, l)] * (x[l] - z[l])).sum::<f64>())
                .collect();
            if !(inside(&z) && inside(&x) && in_inputs(&u)) {
                break;
            }
            let zn = map.eval(&z, &v);
            let mut xn = map.eval(&x, &u);
            for (i, xi) in xn.iter_mut().enumerate() {
                *xi += if rng.random::<bool>() { 1.0 } else { -1.0 } * t.half_width[i];
            }
            for i in 0..n {
                let e = (xn[i] - zn[i]).abs();
                assert!(
                    e <= t.state[k + 1][i] * (1.0 + 1e-12),
                    "stage {}: |e_{i}| = {e} > ē = {}",
                    k + 1,
                    t.state[k + 1][i]
                );
            }
            checked += 1;
            (z, x) = (zn, xn);
        }
    }
    assert!(checked > 1000, "only {checked} stages were checked");
}

/// Tampering with a robust polynomial certificate: a level raised to
/// leave no room for the disturbance, a level lowered below what its SOS
/// certificate proves, a missing level, a set shrunk tenfold and a
/// polynomial law are each refused for that reason.
#[test]
fn tampered_robust_polynomial_certificates_are_refused() {
    let (p, cert) = load("van_der_pol_robust");
    let conditions = |c: Certificate| refusals(&p, c);
    let mut raised = cert.clone();
    raised.sets[0].level = Some(0.99999);
    let found = conditions(raised);
    assert!(
        found.contains(&Condition::NotRobustlyInvariant),
        "{found:?}"
    );
    assert!(found.contains(&Condition::TerminalNotRobust), "{found:?}");

    let mut lowered = cert.clone();
    lowered.sets[1].level = Some(0.3);
    assert_eq!(conditions(lowered), vec![Condition::NotInvariantSos]);

    let mut missing = cert.clone();
    missing.sets[2].level = None;
    assert_eq!(conditions(missing), vec![Condition::NotRobustlyInvariant]);

    let mut small = cert.clone();
    small.sets[1].x_inv *= 100.0;
    small.sets[1].x /= 100.0;
    let found = conditions(small);
    assert!(found.contains(&Condition::TerminalNotRobust), "{found:?}");

    let mut law = cert.clone();
    let mut cubic = mpcbf_dsl::Polynomial::zero(2);
    cubic.add_term(mpcbf_dsl::Monomial(vec![3, 0]), 1e-3);
    law.sets[0].law = Some(vec![cubic]);
    assert_eq!(conditions(law), vec![Condition::RobustLaw]);
}

/// `plant = continuous` on a linear zero-order hold: no model gap (the
/// hold is the flow), so `W` stays the declared box, here none; only the
/// path between samples widens every checked stage, by twice the Euler
/// remainder. Such a spec synthesizes and verifies, and the certificate
/// records the (zero) gap; a certificate for the spec without the entry is
/// refused.
#[test]
fn a_linear_hold_certified_for_the_continuous_plant() {
    let source = std::fs::read_to_string(root().join("specs/linear2d.mpcbf")).unwrap();
    let continuous = source.replace(
        "discretization { method = zoh, dt = 0.01 }",
        "discretization { method = zoh, dt = 0.01, plant = continuous }",
    );
    assert_ne!(source, continuous);
    let p = mpcbf_dsl::compile(&continuous, "linear2d_continuous").unwrap();
    let t = Tube::of(&p)
        .unwrap()
        .expect("a tube without a disturbance section");
    let g = t.sampling.clone().unwrap();
    assert!(t.half_width.iter().all(|m| *m == 0.0));
    assert!(g.model_gap().iter().all(|m| *m == 0.0));
    for k in 1..=p.mpc.horizon {
        for (e, s) in t.state[k].iter().zip(g.segment()) {
            assert!(*e >= s && s > 0.0, "stage {k}: {e} < {s}");
        }
    }
    let (v, _) = mpcbf_codegen::certify::synth::synthesize(&p, &Default::default()).unwrap();
    assert_eq!(v.get().sampling_gap, Some(vec![0.0, 0.0]));
    let nominal = mpcbf_dsl::compile(&source, "linear2d").unwrap();
    let mut cert = v.into_inner();
    cert.spec_sha256 = nominal.spec_sha256.clone();
    let found: Vec<Condition> = verify(&nominal, cert)
        .expect_err("a certificate for the continuous plant is not the model's")
        .into_iter()
        .map(|f| f.condition)
        .collect();
    assert_eq!(found, vec![Condition::SamplingMismatch]);
}

/// E1005 names the parts of W and puts the lever of the largest first: the
/// sampling gap (a smaller dt, with the sample time labelled) where
/// `plant = continuous` makes up W, the declared box where the spec
/// declares all of it (and then says nothing of dt).
#[test]
fn e1005_names_the_share_of_w_and_the_lever_that_moves_it() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/unsynthesizable");
    let error = |name: &str| {
        let text = std::fs::read_to_string(root.join(name)).unwrap();
        let p = mpcbf_dsl::compile(&text, name).unwrap();
        let d = mpcbf_codegen::certify::precheck(&p).expect_err("E1005");
        d.errors.into_iter().next().unwrap()
    };
    let gap = error("sampling_gap_too_wide.mpcbf");
    assert_eq!(gap.code, mpcbf_dsl::Code::TubeTooWide);
    assert!(
        gap.message.contains("is the sampling gap alone"),
        "{}",
        gap.message
    );
    let hint = gap.hint.unwrap();
    assert!(
        hint.starts_with("a smaller dt shrinks the sampling gap (100 % of W)"),
        "{hint}"
    );
    assert!(
        gap.labels.iter().any(|l| l.message.contains("sample time")),
        "the dt is not labelled"
    );
    let declared = error("tube_too_wide.mpcbf");
    assert!(
        declared.message.contains("as declared"),
        "{}",
        declared.message
    );
    let hint = declared.hint.unwrap();
    assert!(hint.starts_with("a smaller `disturbance` box"), "{hint}");
    assert!(!hint.contains("dt"), "{hint}");
}

/// The verified certificate carries the tube verification built, and
/// `lower` takes its tables from it: equal to a fresh build from the
/// problem, present exactly for the specs with a disturbance.
#[test]
fn the_verified_certificate_carries_the_tube_lower_reads() {
    use mpcbf_codegen::certify::tube::Tube;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for (name, robust) in [
        ("linear2d_robust", true),
        ("van_der_pol_robust", true),
        ("linear2d", false),
    ] {
        let c =
            mpcbf_codegen::compile_committed(&root.join(format!("specs/{name}.mpcbf"))).unwrap();
        let fresh = Tube::of(&c.problem).unwrap();
        assert_eq!(c.certificate.tube(), fresh.as_ref(), "{name}");
        assert_eq!(c.certificate.tube().is_some(), robust, "{name}");
        assert_eq!(c.lowered.tube.is_some(), robust, "{name}");
        if let (Some(t), Some(data)) = (c.certificate.tube(), &c.lowered.tube) {
            assert_eq!(data.half_width, t.half_width, "{name}");
            let boxes: Vec<f64> = t.state.iter().flatten().copied().collect();
            assert_eq!(data.state, boxes, "{name}");
        }
    }
}

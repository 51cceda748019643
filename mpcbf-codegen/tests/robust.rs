//! Robust certificates and the tube (docs/robust.md): the tables against
//! closed forms, and tampered certificates refused for the right reason.

use std::path::{Path, PathBuf};

use mpcbf_codegen::certificate::Certificate;
use mpcbf_codegen::tube::Tube;
use mpcbf_codegen::verify::{Condition, verify};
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
    let cert =
        mpcbf_codegen::certificate::read(&mpcbf_codegen::certificate::path_for(&spec)).unwrap();
    (p, cert)
}

/// linear2d is Schur stable, so the tube gain is zero and `Φ = A_d`:
/// `ē_1 = m`, `ē_2 = m + |A_d| m`, …, and for the unit disc (`H = −2I`)
/// `κ_k = ½ ē_kᵀ|H|ē_k = ‖ē_k‖²`. Inputs are not tightened (`K_t = 0`).
/// Tolerance 1e-15 relative: sums of a few products.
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
            assert!(
                (t.state[k][l] - e[l]).abs() <= 1e-15 * e[l].max(1e-300),
                "ē_{k}"
            );
        }
        let disc = e.norm_squared();
        assert!(
            (t.safe[k][0] - disc).abs() <= 1e-15 * disc.max(1e-300),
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
    assert!(phi.complex_eigenvalues().iter().all(|l| l.norm() < 1.0));
    for k in 1..t.inputs.len() {
        for i in 0..p.m() {
            assert!(t.inputs[k][i] > t.inputs[k - 1][i]);
        }
    }
}

/// The committed robust certificates verify, and say how robust they are.
#[test]
fn committed_robust_certificates_verify_with_robust_margins() {
    for name in ["linear2d_robust", "double_integrator_robust"] {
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
    let conditions = |c: Certificate| -> Vec<Condition> {
        verify(&p, c)
            .expect_err("must be refused")
            .into_iter()
            .map(|f| f.condition)
            .collect()
    };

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

//! Polynomial dynamics (docs/certificate.md, "Polynomial dynamics"): the
//! committed certificates verify; an independent sampled check of every
//! set holds, and rejects hand-edited certificates; tampering is refused
//! by the gate; and a scalar system's largest invariant interval, known in
//! closed form, bounds what synthesis finds.

use mpcbf_codegen::certify::certificate::{Certificate, CertifiedSet};
use mpcbf_codegen::certify::verify::{Condition, verify};
use mpcbf_dsl::Problem;
use nalgebra::{DMatrix, DVector};

mod common;
use common::{law_input, load, set_samples};

const SPECS: [&str; 2] = ["van_der_pol", "rigid_body"];

/// What the sampled check found on one set: the worst values over the
/// samples of `1 − h(δ⁺)`'s complement, the inputs' and the safe set's.
#[derive(Debug)]
struct Sampled {
    /// `min 1 − δ⁺ᵀPδ⁺` (invariance holds where ≥ 0).
    invariance: f64,
    /// `min` distance of the law's input to its bounds.
    inputs: f64,
    /// `min_i g_i(x)` over the set.
    safe: f64,
}

/// Dense samples of the set `δᵀPδ ≤ 1` (its boundary, where the conditions
/// are tightest, and its interior), each pushed through the spec's map
/// evaluated directly from the JSON model's polynomials, under the law
/// `ū + Kδ + law(δ)` evaluated term by term. Independent of the verifier's
/// code (`closed_loop`, `sos`, `rigor`).
fn sampled(p: &Problem, set: &CertifiedSet, samples: usize, seed: u64) -> Sampled {
    let map = &p.polynomial.as_ref().unwrap().discrete;
    let n = p.n();
    let mut out = Sampled {
        invariance: f64::INFINITY,
        inputs: f64::INFINITY,
        safe: f64::INFINITY,
    };
    for delta in set_samples(set, samples, seed) {
        let x: Vec<f64> = (0..n).map(|i| set.center[i] + delta[i]).collect();
        let u = law_input(set, &delta);
        let next = map.eval(&x, &u);
        let dn = DVector::from_iterator(n, (0..n).map(|i| next[i] - set.center[i]));
        out.invariance = out
            .invariance
            .min(1.0 - (dn.transpose() * &set.x_inv * &dn)[(0, 0)]);
        for (b, ui) in p.input_bounds.iter().zip(&u) {
            out.inputs = out.inputs.min((b.upper - ui).min(ui - b.lower));
        }
        out.safe = out.safe.min(p.safe_margin(&x));
    }
    out
}

/// Sampled tolerance: f64 evaluation of a handful of products, relative to
/// values of order 1.
const SAMPLE_TOL: f64 = 1e-12;

fn holds(s: &Sampled) -> bool {
    s.invariance >= -SAMPLE_TOL && s.inputs >= -SAMPLE_TOL && s.safe >= -SAMPLE_TOL
}

#[test]
fn committed_polynomial_certificates_verify() {
    for name in SPECS {
        let (p, cert) = load(name);
        let v = verify(&p, cert).unwrap_or_else(|f| panic!("{name}: {f:?}"));
        for (set, facts) in v.get().sets.iter().zip(v.facts()) {
            assert!(
                set.invariance.is_some(),
                "{name}: an SOS invariance certificate"
            );
            assert!(
                facts.margins.invariance > 1e-9,
                "{name}: {:?}",
                facts.margins
            );
        }
    }
    // The Van der Pol certificate was made with a polynomial feedback; at
    // the origin, where the field is odd, its quadratic terms vanish (below
    // 10⁻¹² of the gain, they were dropped), so that law is linear.
    let (_, cert) = load("van_der_pol");
    assert!(
        cert.sets
            .iter()
            .filter(|s| s.fixed_point != "origin")
            .all(|s| s.law.is_some() && !s.input_certificates.is_empty())
    );
}

/// 4000 samples per set (half on the boundary), under the exact map.
#[test]
fn sampled_check_holds_on_every_certified_set() {
    for name in SPECS {
        let (p, cert) = load(name);
        for (j, set) in cert.sets.iter().enumerate() {
            let s = sampled(&p, set, 4000, j as u64);
            assert!(holds(&s), "{name}/{}: {s:?}", set.fixed_point);
        }
    }
}

/// A set enlarged by hand: the sampled check finds a violation, and the
/// gate refuses it (its SOS certificates no longer fit the set).
#[test]
fn an_enlarged_set_fails_both_checks() {
    for name in SPECS {
        let (p, cert) = load(name);
        for j in 0..cert.sets.len() {
            let mut bad = cert.clone();
            let set = &mut bad.sets[j];
            set.x_inv = &set.x_inv * 0.25;
            set.x = &set.x * 4.0;
            assert!(
                !holds(&sampled(&p, &bad.sets[j], 4000, 7)),
                "{name}/{j}: the sample check must catch it"
            );
            assert!(verify(&p, bad).is_err(), "{name}/{j}");
        }
    }
}

/// A law, Gram matrix or multiplier changed beyond what the certificate's
/// slack covers is refused. (A change within the slack is not tampering
/// the gate can or should see: the certificate then proves the changed
/// data too, which is what a proof does.)
#[test]
fn tampered_sos_data_is_refused() {
    let (p, cert) = load("van_der_pol");
    let invariance_failed = |c: Certificate| match verify(&p, c) {
        Ok(_) => false,
        Err(f) => f.iter().any(|f| f.condition == Condition::NotInvariantSos),
    };
    // No feedback at the origin, where μ = 1 makes it unstable.
    let mut gain = cert.clone();
    gain.sets[1].k.fill(0.0);
    gain.sets[1].law = None;
    gain.sets[1].input_certificates.clear();
    assert!(invariance_failed(gain), "the open loop");
    // A quadratic term added to the law: u changes by up to 5·δ₁² ≈ 2.
    let mut law = cert.clone();
    law.sets[0].law.as_mut().unwrap()[0].add_term(mpcbf_dsl::Monomial(vec![2, 0]), 5.0);
    assert!(invariance_failed(law), "a law with 5·δ₁² added");
    // The Gram matrix of another set.
    let mut gram = cert.clone();
    gram.sets[0].invariance = cert.sets[2].invariance.clone();
    assert!(invariance_failed(gram), "another set's Gram matrix");
    // Half of one diagonal entry removed: the residual's constant term is
    // then G₀₀/2, so the bound N·G₀₀/2 (N = 10) exceeds λ_min(G) ≤ G₀₀ and
    // no slack can absorb it.
    let mut entry = cert.clone();
    let g = &mut entry.sets[0].invariance.as_mut().unwrap().gram;
    g[(0, 0)] *= 0.5;
    assert!(invariance_failed(entry), "a Gram entry changed");
    let mut gone = cert.clone();
    gone.sets[2].invariance = None;
    assert!(invariance_failed(gone), "no invariance certificate");
    // A law with a linear term in its higher part is malformed.
    let mut malformed = cert.clone();
    malformed.sets[0].law.as_mut().unwrap()[0].add_term(mpcbf_dsl::Monomial::var(2, 0), 0.1);
    let f = verify(&p, malformed).unwrap_err();
    assert!(
        f.iter().any(|f| f.condition == Condition::MalformedLaw),
        "{f:?}"
    );
    // A polynomial law on matrix dynamics is malformed too.
    let (lp, mut lc) = load("linear2d");
    lc.sets[0].law = Some(vec![mpcbf_dsl::Polynomial::zero(2)]);
    let f = verify(&lp, lc).unwrap_err();
    assert!(
        f.iter().any(|f| f.condition == Condition::MalformedLaw),
        "{f:?}"
    );
}

/// `x⁺ = x/2 + x³` (the input has no effect): `|x⁺| > |x|` exactly when
/// `x² > 1/2`, so the largest invariant interval around 0 is
/// `|x| ≤ 1/√2`. Synthesis must stay inside it (soundness; tolerance
/// 1e-12) and reach 95 % of it (quality): the contraction `λ = 0.98` alone
/// caps it at `sqrt(√0.98 − 1/2) ≈ 0.9950/√2`.
#[cfg(feature = "solver")]
#[test]
fn scalar_largest_invariant_interval() {
    let src = "system scalar\nstates x\ninputs u\n\
               dynamics polynomial discrete {\n  x+ = 0.5*x + x^3 + 0*u\n}\n\
               safe_set { x^2 <= 4 }\ninput_constraints { -1 <= u <= 1 }\n\
               fixed_points { origin = [0] }\nmpc {\n  horizon = 5\n  goal = origin\n}\n";
    let p = mpcbf_dsl::compile(src, "scalar.mpcbf").unwrap();
    let (v, _) = mpcbf_codegen::certify::synth::synthesize(&p, &Default::default()).unwrap();
    let set = &v.get().sets[0];
    let r = 1.0 / set.x_inv[(0, 0)].sqrt();
    let bound = 0.5f64.sqrt();
    assert!(
        r <= bound + 1e-12,
        "r = {r} exceeds the largest invariant interval {bound}"
    );
    assert!(r >= 0.95 * bound, "r = {r} is below 95 % of {bound}");
    // Just beyond the bound the map expands: no certificate can exist, and
    // an invented one is refused.
    let mut bad = v.get().clone();
    let r_bad = bound * 1.01;
    bad.sets[0].x_inv = DMatrix::from_element(1, 1, 1.0 / (r_bad * r_bad));
    bad.sets[0].x = DMatrix::from_element(1, 1, r_bad * r_bad);
    assert!(verify(&p, bad).is_err());
}

/// With `Y(δ)` of degree 1 the law gains quadratic terms; synthesis
/// certifies their input bounds by SOS, and the sampled check holds.
#[cfg(feature = "solver")]
#[test]
fn polynomial_feedback_synthesizes_and_samples_clean() {
    let (p, _) = load("rigid_body");
    let opts = mpcbf_codegen::certify::synth::Options {
        feedback_degree: 1,
        ..Default::default()
    };
    let (v, _) = mpcbf_codegen::certify::synth::synthesize(&p, &opts).unwrap();
    for (j, set) in v.get().sets.iter().enumerate() {
        assert!(
            set.law
                .as_ref()
                .is_some_and(|l| l.iter().any(|q| !q.is_zero()))
        );
        assert_eq!(set.input_certificates.len(), 2 * p.m());
        let s = sampled(&p, set, 4000, 100 + j as u64);
        assert!(holds(&s), "{}: {s:?}", set.fixed_point);
    }
}

/// Every polynomial spec synthesizes from scratch with the default options
/// (a linear law), and its sets pass the sampled check.
#[cfg(feature = "solver")]
#[test]
fn every_polynomial_spec_synthesizes() {
    for name in SPECS {
        let (p, _) = load(name);
        let (v, _) = mpcbf_codegen::certify::synth::synthesize(&p, &Default::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(v.get().sets.len(), p.fixed_points.len());
        for (j, set) in v.get().sets.iter().enumerate() {
            assert!(set.law.is_none(), "{name}: degree 0 is a linear law");
            let s = sampled(&p, set, 2000, 200 + j as u64);
            assert!(holds(&s), "{name}/{}: {s:?}", set.fixed_point);
        }
    }
}

/// A nominal polynomial certificate does not pass as a robust one: with a
/// disturbance box added to the problem and the certificate, every set
/// lacks the level that leaves room for it, and the gate refuses.
#[test]
fn a_nominal_polynomial_certificate_is_not_robust() {
    let (mut p, cert) = load("van_der_pol");
    p.disturbance = Some(mpcbf_dsl::problem::Disturbance {
        lower: vec![-1e-3; 2],
        upper: vec![1e-3; 2],
    });
    let mut cert = cert;
    cert.disturbance = p.disturbance.clone();
    let f = verify(&p, cert).unwrap_err();
    assert_eq!(f.len(), p.fixed_points.len(), "{f:?}");
    assert!(
        f.iter()
            .all(|f| f.condition == Condition::NotRobustlyInvariant),
        "{f:?}"
    );
}

//! Synthesis and verification. The sampled checks here use only the
//! problem's matrices and polynomials, never the verifier, so they test the
//! verifier's claims independently.

use mpcbf_codegen::certify::certificate::{Certificate, CertifiedSet};
use mpcbf_codegen::certify::synth::{Cause, Options, SynthError, SynthFailure, synthesize};
use mpcbf_codegen::certify::verify::{Condition, verify};
use mpcbf_dsl::Problem;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn spec(name: &str) -> Problem {
    let path = root().join("specs").join(name);
    mpcbf_dsl::compile(&std::fs::read_to_string(&path).unwrap(), name).unwrap()
}

fn inline(src: &str) -> Problem {
    mpcbf_dsl::compile(src, "inline.mpcbf").unwrap_or_else(|e| panic!("{e}"))
}

/// A seeded generator (ChaCha8, as the lab uses), so failures reproduce,
/// with the draws the sampled checks need.
struct Sampler(ChaCha8Rng);
impl Sampler {
    fn next(&mut self) -> f64 {
        self.0.random::<f64>()
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-300), self.next());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
    fn unit(&mut self, n: usize) -> DVector<f64> {
        let v = DVector::from_fn(n, |_, _| self.normal());
        &v / v.norm()
    }
}

/// Samples the boundary and the interior of every set and checks, with the
/// problem's own data: one closed-loop step from the boundary stays in the
/// set (tolerance 1e-9 on h), and every sample satisfies every safe-set
/// constraint and every input bound (tolerance 1e-12).
fn sampled_checks(p: &Problem, cert: &Certificate, samples: usize) {
    let mut rng = Sampler(ChaCha8Rng::seed_from_u64(0x9e37_79b9_7f4a_7c15));
    let n = p.n();
    for set in &cert.sets {
        let chol = nalgebra::Cholesky::new(set.x.clone()).expect("X is positive definite");
        let l = chol.l();
        let center = DVector::from_column_slice(&set.center);
        let h = |x: &DVector<f64>| {
            let d = x - &center;
            1.0 - (d.transpose() * &set.x_inv * &d)[(0, 0)]
        };
        for k in 0..samples {
            let dir = rng.unit(n);
            // Half on the boundary, half inside.
            let radius = if k % 2 == 0 {
                1.0
            } else {
                rng.next().powf(1.0 / n as f64)
            };
            let d = &l * dir * radius;
            let x = &center + &d;
            let u = DVector::from_column_slice(&set.input) + &set.k * &d;
            for (i, b) in p.input_bounds.iter().enumerate() {
                assert!(
                    u[i] >= b.lower - 1e-12 && u[i] <= b.upper + 1e-12,
                    "{}: input {} = {} leaves [{}, {}]",
                    set.fixed_point,
                    b.input,
                    u[i],
                    b.lower,
                    b.upper
                );
            }
            for c in &p.safe_set {
                let g = c.g.eval(x.as_slice());
                assert!(
                    g >= -1e-12,
                    "{}: sample violates `{}` (g = {g})",
                    set.fixed_point,
                    c.source
                );
            }
            if radius == 1.0 {
                let next = &p.discrete.a * &x
                    + &p.discrete.b * &u
                    + DVector::from_column_slice(&p.discrete.c);
                assert!(
                    h(&next) >= -1e-9,
                    "{}: a boundary point leaves the set after one step (h = {})",
                    set.fixed_point,
                    h(&next)
                );
            }
        }
    }
}

/// The baseline alone is what `baseline_only` returns, and on linear2d the
/// S-lemma refinement strictly improves the outer two sets.
#[test]
fn refinement_improves_on_the_baseline_for_linear2d() {
    let p = spec("linear2d.mpcbf");
    let (full, _) = synthesize(&p, &Options::default()).unwrap();
    let (base, _) = synthesize(
        &p,
        &Options {
            baseline_only: true,
            ..Options::default()
        },
    )
    .unwrap();
    for j in [0, 2] {
        assert!(
            full.facts()[j].log_det > base.facts()[j].log_det + 0.1,
            "set {j} did not improve"
        );
    }
}

#[test]
fn linear2d_gets_three_verified_sets() {
    let p = spec("linear2d.mpcbf");
    let (cert, _) = synthesize(&p, &Options::default()).unwrap();
    let cert = cert.into_inner();
    assert_eq!(cert.sets.len(), 3);
    // The outer fixed points have ū = ±1 on the bound: their feedback is exactly zero.
    assert!(cert.sets[0].k.iter().all(|v| *v == 0.0));
    assert!(cert.sets[2].k.iter().all(|v| *v == 0.0));
    assert!(cert.sets[1].k.iter().any(|v| *v != 0.0));
    sampled_checks(&p, &cert, 4000);
}

#[test]
fn every_spec_synthesizes_and_beats_the_halfspace_baseline() {
    for name in [
        "linear2d.mpcbf",
        "double_integrator.mpcbf",
        "quadrotor.mpcbf",
    ] {
        let p = spec(name);
        let (cert, reports) =
            synthesize(&p, &Options::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        for ((set, facts), r) in cert.get().sets.iter().zip(cert.facts()).zip(&reports) {
            // Both are verified volumes: the baseline (obstacles as supporting
            // halfspaces, other quadratics as inscribed balls) goes through the
            // same gate, and the refinement only ever accepts growth.
            assert!(
                facts.log_det >= r.baseline_log_det,
                "{name}/{}: log det {} below the baseline {}",
                set.fixed_point,
                facts.log_det,
                r.baseline_log_det
            );
        }
        sampled_checks(&p, cert.get(), if p.n() > 4 { 400 } else { 2000 });
    }
}

/// x⁺ = 1.2 x + u, |x| ≤ 10, |u| ≤ 1: invariance needs |1.2 + K| ≤ √(1−ε),
/// so |K| ≥ 0.2 and the input bound allows |x| ≤ 1/|K| = 5: X → 25.
#[test]
fn scalar_unstable_system_matches_the_analytic_interval() {
    let p = inline(
        "system plant\nstates x\ninputs u\ndynamics discrete { A = [[1.2]], B = [[1]] }\n\
         safe_set { -10 <= x <= 10 }\ninput_constraints { -1 <= u <= 1 }\n\
         fixed_points { origin = [0] }\nmpc { horizon = 5, goal = origin }\n",
    );
    let (cert, _) = synthesize(&p, &Options::default()).unwrap();
    let set = &cert.get().sets[0];
    assert!(
        (set.x[(0, 0)] - 25.0).abs() <= 25.0 * 1e-4,
        "X = {}",
        set.x[(0, 0)]
    );
    assert!((set.k[(0, 0)] + 0.2).abs() <= 1e-4, "K = {}", set.k[(0, 0)]);
}

/// x⁺ = 0.5 x with no input authority, inside the unit disc: the largest
/// invariant ellipsoid is the disc itself, X = I (tolerance 1e-5).
#[test]
fn stable_2d_system_fills_the_unit_disc() {
    let p = inline(
        "system plant\nstates x, y\ninputs u\ndynamics discrete { A = [[0.5, 0], [0, 0.5]], B = [[0], [0]] }\n\
         safe_set { x^2 + y^2 <= 1 }\ninput_constraints { -1 <= u <= 1 }\n\
         fixed_points { origin = [0, 0] }\nmpc { horizon = 5, goal = origin }\n",
    );
    let (cert, _) = synthesize(&p, &Options::default()).unwrap();
    let x = &cert.get().sets[0].x;
    assert!((x - DMatrix::identity(2, 2)).amax() <= 1e-5, "X = {x}");
}

#[test]
fn unstabilizable_fixed_point_is_named() {
    let p = inline(
        "system plant\nstates x\ninputs u\ndynamics discrete { A = [[1.1]], B = [[0]] }\n\
         safe_set { -1 <= x <= 1 }\ninput_constraints { -1 <= u <= 1 }\n\
         fixed_points { stuck = [0] }\nmpc { horizon = 5, goal = stuck }\n",
    );
    match synthesize(&p, &Options::default()) {
        Err(e) => assert_eq!(
            e.failures,
            vec![SynthFailure {
                fixed_point: Some("stuck".into()),
                cause: Cause::Unstabilizable { mode: "1.1".into() }
            }]
        ),
        other => panic!("expected an unstabilizable point, got {other:?}"),
    }
}

/// Told apart from an unstabilizable one: a mode that an input could move,
/// but only one that sits on its bound at the point, which gets no
/// feedback. Every failing point is reported, not only the first.
#[test]
fn an_input_on_its_bound_is_named_as_the_cause() {
    let p = inline(
        "system plant\nstates x, y\ninputs u, v\n\
         dynamics discrete { A = [[1.2, 0], [0, 0.5]], B = [[1, 0], [0, 1]], c = [-1.2, 0] }\n\
         safe_set { -3 <= x <= 3\n -3 <= y <= 3 }\ninput_constraints { -1 <= u <= 1\n -1 <= v <= 1 }\n\
         fixed_points { edge = [1, 0]\n other = [1, 1] }\nmpc { horizon = 5, goal = edge }\n",
    );
    let e = synthesize(&p, &Options::default()).unwrap_err();
    assert_eq!(e.codes(), vec![mpcbf_dsl::Code::InputOnBound; 2], "{e}");
    for (f, name) in e.failures.iter().zip(["edge", "other"]) {
        assert_eq!(f.fixed_point.as_deref(), Some(name));
        match &f.cause {
            Cause::InputOnBound { inputs, .. } => assert_eq!(inputs, &["u".to_string()]),
            other => panic!("{other:?}"),
        }
    }
    let d = e.diagnostics(&p).expect("a spec has a source map");
    let text = d.render_plain();
    assert!(
        text.contains("E1001") && text.contains("inline.mpcbf:"),
        "{text}"
    );
}

fn tampered(f: impl Fn(&mut CertifiedSet)) -> bool {
    let p = spec("linear2d.mpcbf");
    let mut cert = synthesize(&p, &Options::default()).unwrap().0.into_inner();
    f(&mut cert.sets[1]);
    verify(&p, cert).is_err()
}

#[test]
fn tampered_certificates_are_rejected() {
    // A larger set: P scaled down (and X up to stay consistent).
    assert!(tampered(|s| {
        s.x_inv /= 1.5;
        s.x *= 1.5;
    }));
    // One changed entry of P.
    assert!(tampered(|s| s.x_inv[(0, 0)] *= 0.9));
    // A changed gain.
    // (A modest gain change can still be a valid certificate; this one is not.)
    assert!(tampered(|s| s.k[(0, 0)] += 100.0));
    // Wrong dimensions.
    assert!(tampered(|s| s.k = DMatrix::zeros(1, 3)));
    // A moved center.
    assert!(tampered(|s| s.center[0] += 1e-3));
    // A wrong spec hash.
    let p = spec("linear2d.mpcbf");
    let mut cert = synthesize(&p, &Options::default()).unwrap().0.into_inner();
    cert.spec_sha256 = "0".repeat(64);
    assert!(verify(&p, cert).is_err());
    // And the untouched certificate passes, so the checks above are meaningful.
    let cert = synthesize(&p, &Options::default()).unwrap().0.into_inner();
    assert!(verify(&p, cert).is_ok());
}

fn random_spec(
    n: usize,
    a: &[f64],
    b: &[f64],
    boxes: &[f64],
    ball: Option<(f64, Vec<f64>)>,
) -> String {
    let names: Vec<String> = (0..n).map(|i| format!("x{i}")).collect();
    let row = |r: &[f64]| {
        format!(
            "[{}]",
            r.iter()
                .map(|v| format!("{v:.6}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let a_rows: Vec<String> = (0..n).map(|i| row(&a[i * n..(i + 1) * n])).collect();
    let b_rows: Vec<String> = (0..n).map(|i| row(&b[i..i + 1])).collect();
    let mut safe: Vec<String> = names
        .iter()
        .zip(boxes)
        .map(|(x, w)| format!("-{w:.6} <= {x} <= {w:.6}"))
        .collect();
    if let Some((r, c)) = ball {
        let terms: Vec<String> = names
            .iter()
            .zip(&c)
            .map(|(x, ci)| format!("({x} - {ci:.6})^2"))
            .collect();
        safe.push(format!("{} >= {:.6}", terms.join(" + "), r * r));
    }
    format!(
        "system plant\nstates {}\ninputs u\ndynamics discrete {{\n A = [{}]\n B = [{}]\n}}\nsafe_set {{\n{}\n}}\n\
         input_constraints {{ -1 <= u <= 1 }}\nfixed_points {{ origin = [{}] }}\nmpc {{ horizon = 5, goal = origin }}\n",
        names.join(", "),
        a_rows.join(", "),
        b_rows.join(", "),
        safe.join("\n"),
        vec!["0"; n].join(", ")
    )
}

proptest! {
    // A fixed seed, like the sampler's: the run on CI is the run that passed here.
    #![proptest_config(ProptestConfig {
        cases: 24,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_5717),
        ..ProptestConfig::default()
    })]

    /// Random stable and unstable systems with 2–4 states and random box
    /// and ball constraints: every certificate that synthesis accepts passes
    /// the sampled checks. Synthesis may also refuse (e.g. unstabilizable),
    /// but never with a panic.
    #[test]
    fn accepted_certificates_pass_sampled_checks(
        n in 2usize..=4,
        a in prop::collection::vec(-1.2f64..1.2, 16),
        b in prop::collection::vec(-1.0f64..1.0, 4),
        boxes in prop::collection::vec(0.5f64..3.0, 4),
        ball in prop::option::of((0.1f64..0.4, prop::collection::vec(-1.0f64..1.0, 4))),
    ) {
        let ball = ball.and_then(|(r, c)| {
            let c: Vec<f64> = c[..n].to_vec();
            let dist = c.iter().map(|v| v * v).sum::<f64>().sqrt();
            (dist > r + 0.05).then_some((r, c))
        });
        let src = random_spec(n, &a[..n * n], &b[..n], &boxes[..n], ball);
        let p = inline(&src);
        if let Ok((cert, _)) = synthesize(&p, &Options::default()) {
            sampled_checks(&p, cert.get(), 200);
        }
    }
}

/// A written certificate is reused (verification only) while the spec is
/// unchanged, and a hand-edited one is rejected, not silently replaced.
#[test]
fn certificate_files_are_reused_and_tamper_checked() {
    let dir = std::env::temp_dir().join(format!("mpcbf-cert-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let spec_path = dir.join("linear2d.mpcbf");
    std::fs::copy(root().join("specs/linear2d.mpcbf"), &spec_path).unwrap();
    let p = mpcbf_dsl::compile(
        &std::fs::read_to_string(&spec_path).unwrap(),
        "linear2d.mpcbf",
    )
    .unwrap();
    let cert_path = mpcbf_codegen::certify::certificate::path_for(&spec_path);
    let (cert, how, _) = mpcbf_codegen::certify(&p, Some(&cert_path), &Options::default()).unwrap();
    assert_eq!(
        how,
        mpcbf_codegen::Provenance::Synthesized {
            replaced_stale: false
        }
    );
    assert!(mpcbf_codegen::certify::certificate::write(&cert_path, &cert).unwrap());
    assert!(
        !mpcbf_codegen::certify::certificate::write(&cert_path, &cert).unwrap(),
        "unchanged bytes are not rewritten"
    );

    let (again, how, _) =
        mpcbf_codegen::certify(&p, Some(&cert_path), &Options::default()).unwrap();
    assert_eq!(
        how,
        mpcbf_codegen::Provenance::Reused {
            format: mpcbf_codegen::certify::certificate::CERTIFICATE_FORMAT
        }
    );
    assert_eq!(again.get().sets.len(), 3);

    let text = std::fs::read_to_string(&cert_path).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let entry = &mut v["sets"][2]["k"][0][0];
    *entry = serde_json::json!(0.5);
    std::fs::write(&cert_path, serde_json::to_string(&v).unwrap()).unwrap();
    let err = mpcbf_codegen::certify(&p, Some(&cert_path), &Options::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("edited or corrupted") && err.contains("upper"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Degree-4 constraints get SOS certificates whose Gram matrices the
/// verifier checks; a perturbed Gram matrix is rejected.
#[test]
fn quartic_constraints_get_checked_sos_certificates() {
    use mpcbf_codegen::certify::certificate::Multiplier;
    let p = spec("superellipse.mpcbf");
    let verified = synthesize(&p, &Options::default()).unwrap().0;
    let semi_axes = verified.facts()[0].semi_axes.clone();
    let cert = verified.into_inner();
    let Multiplier::Sos { gram, .. } = &cert.sets[0].multipliers[0] else {
        panic!("expected an SOS certificate")
    };
    assert_eq!(gram.nrows(), 6, "monomials of degree ≤ 2 in two variables");
    // The largest disc inside x⁴ + v⁴ ≤ 1 has radius 1: the set at the
    // origin reaches it along its long axis (tolerance 1e-3).
    assert!((semi_axes[0] - 1.0).abs() <= 1e-3, "{semi_axes:?}");
    let mut bad = cert.clone();
    if let Multiplier::Sos { gram, .. } = &mut bad.sets[0].multipliers[0] {
        gram[(0, 0)] -= 0.5;
    }
    assert!(verify(&p, bad).is_err());
    assert!(verify(&p, cert).is_ok());
}

/// With dt = 1e-6, A_d ≈ I and the invariance LMI is nearly singular.
/// Synthesis must either produce sets that pass the sampled checks or fail
/// with a message that names a fixed point; never panic, never a wrong set.
#[test]
fn tiny_time_step_is_solved_or_rejected_with_a_reason() {
    let src = std::fs::read_to_string(root().join("specs/linear2d.mpcbf"))
        .unwrap()
        .replace("dt = 0.01", "dt = 1e-6");
    let p = inline(&src);
    match synthesize(&p, &Options::default()) {
        Ok((cert, _)) => sampled_checks(&p, cert.get(), 500),
        Err(e) => {
            let msg = e.to_string();
            assert!(
                ["lower", "origin", "upper"].iter().any(|n| msg.contains(n)),
                "{msg}"
            );
        }
    }
}

/// The paper's Remark 1 gap: an undamped oscillator with no input is
/// invariant in continuous time (circles), but forward Euler makes every
/// sample grow by √(1 + dt²). The continuous-time condition is satisfiable;
/// the gate must reject its set for the sampled model, and the discrete
/// condition must report the point as unstabilizable.
#[test]
fn continuous_time_invariance_is_not_trusted_for_the_sampled_model() {
    let p = inline(
        "system osc\nstates x, v\ninputs u\ndynamics continuous { A = [[0, 1], [-1, 0]], B = [[0], [0]] }\n\
         discretization { method = euler, dt = 0.1 }\nsafe_set { x^2 + v^2 <= 1 }\n\
         input_constraints { -1 <= u <= 1 }\nfixed_points { origin = [0, 0] }\nmpc { horizon = 5, goal = origin }\n",
    );
    let ct = Options {
        invariance: mpcbf_codegen::certify::certificate::Invariance::Continuous,
        ..Options::default()
    };
    match synthesize(&p, &ct).map_err(only) {
        Err((_, Cause::Verification(f))) => {
            assert_eq!(f[0].condition, Condition::NotInvariant, "{f:?}")
        }
        other => panic!("the continuous-time set must fail verification, got {other:?}"),
    }
    match synthesize(&p, &Options::default()).map_err(only) {
        Err((fixed_point, Cause::Unstabilizable { .. })) => {
            assert_eq!(fixed_point.as_deref(), Some("origin"));
        }
        other => panic!("expected the discrete condition to be infeasible, got {other:?}"),
    }
}

/// Synthesis re-checks what validation already guarantees, so a problem
/// model built by other means cannot slip through: a fixed point outside the
/// safe set, and one whose equilibrium input leaves its bounds, are named.
#[test]
fn synthesis_guards_name_the_fixed_point() {
    let mut p = spec("linear2d.mpcbf");
    p.fixed_points[1].state = vec![-0.4, 0.4];
    match synthesize(&p, &Options::default()).map_err(only) {
        Err((fixed_point, Cause::NotInside { .. })) => {
            assert_eq!(fixed_point.as_deref(), Some("origin"))
        }
        other => panic!("{other:?}"),
    }
    let mut p = spec("linear2d.mpcbf");
    p.fixed_points[2].input = vec![1.5];
    match synthesize(&p, &Options::default()).map_err(only) {
        Err((fixed_point, Cause::InputOutsideBounds { .. })) => {
            assert_eq!(fixed_point.as_deref(), Some("upper"))
        }
        other => panic!("{other:?}"),
    }
}

/// The one failure of an error that must have exactly one.
fn only(e: SynthError) -> (Option<String>, Cause) {
    assert_eq!(e.failures.len(), 1, "{e}");
    let f = e.failures.into_iter().next().unwrap();
    (f.fixed_point, f.cause)
}

/// A double integrator sampled at about 1 kHz, found by the back-end
/// property test: Clarabel ends the baseline at reduced accuracy
/// (`AlmostSolved`), which used to fail the point (E1006). No answer is
/// trusted anyway, so it is certified like any other and verifies.
#[test]
fn a_reduced_accuracy_answer_is_certified_not_refused() {
    let p = inline(
        "system plant\nstates p, v\ninputs u\n\
         dynamics continuous { A = [[0, 1], [0, 0]], B = [[0], [1]] }\n\
         discretization { method = zoh, dt = 0.001089 }\n\
         safe_set { -2.244 <= p <= 2.244\n -1 <= v <= 1 }\n\
         input_constraints { -1.954 <= u <= 1.954 }\n\
         fixed_points { home = [0, 0] }\n\
         mpc { horizon = 7, goal = home, state_weight = diag(4.066, 4.232), input_weight = 0.936 }\n",
    );
    let (cert, _) = synthesize(&p, &Options::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cert.get().sets.len(), 1);
}

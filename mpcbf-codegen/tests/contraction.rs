//! Contraction claims (docs/certificate.md, "Contraction"): every committed
//! set carries one that verifies; an independent sampled check of
//! `V(δ⁺) ≤ λV(δ) + μ` holds on every set; a claim beyond what the law
//! does is refused; and the arrival bound is what the claim implies.

use mpcbf_codegen::certify::certificate::{Certificate, CertifiedSet, Contraction};
use mpcbf_codegen::certify::verify::{Condition, verify};
use mpcbf_dsl::Problem;
use nalgebra::DVector;

mod common;
use common::{law_input, load, set_samples};

const SPECS: [&str; 10] = [
    "double_integrator",
    "double_integrator_auto",
    "double_integrator_robust",
    "linear2d",
    "linear2d_robust",
    "maze",
    "quadrotor",
    "rigid_body",
    "superellipse",
    "van_der_pol",
];

/// The exact model's step from `x` under input `u`: the discretized matrices,
/// or the polynomial map, evaluated directly from the problem model.
fn step(p: &Problem, x: &[f64], u: &[f64]) -> Vec<f64> {
    if let Some(poly) = &p.polynomial {
        return poly.discrete.eval(x, u);
    }
    let d = &p.discrete;
    let next = &d.a * DVector::from_column_slice(x)
        + &d.b * DVector::from_column_slice(u)
        + DVector::from_column_slice(&d.c);
    next.iter().copied().collect()
}

/// The worst `V(δ⁺) − λV(δ) − μ` over samples of the set (half on its
/// boundary), relative to `1`: the claim holds where it is ≤ 0. Independent
/// of the verifier's code.
fn worst_excess(p: &Problem, set: &CertifiedSet, c: &Contraction, samples: usize) -> f64 {
    let n = p.n();
    let v = |d: &DVector<f64>| (d.transpose() * &set.x_inv * d)[(0, 0)];
    let mut worst = f64::NEG_INFINITY;
    for delta in set_samples(set, samples, 7) {
        let x: Vec<f64> = (0..n).map(|i| set.center[i] + delta[i]).collect();
        let u = law_input(set, &delta);
        let next = step(p, &x, &u);
        let dn = DVector::from_iterator(n, (0..n).map(|i| next[i] - set.center[i]));
        worst = worst.max(v(&dn) - c.lambda * v(&delta) - c.mu);
    }
    worst
}

/// Sampled tolerance: f64 evaluation of a step and two quadratic forms of
/// values of order 1.
const SAMPLE_TOL: f64 = 1e-12;

#[test]
fn every_committed_set_has_a_verified_contraction_that_samples_hold() {
    for name in SPECS {
        let (p, cert) = load(name);
        let v = verify(&p, cert.clone()).unwrap_or_else(|f| panic!("{name}: {f:?}"));
        let mut line = format!("{name}:");
        for (set, facts) in cert.sets.iter().zip(v.facts()) {
            let c = set
                .contraction
                .as_ref()
                .unwrap_or_else(|| panic!("{name}/{}: no contraction claim", set.fixed_point));
            let rate = facts.contraction.expect("a verified claim has a rate");
            assert!(rate.lambda < 1.0 && rate.margin > 0.0);
            assert_eq!(c.sos.is_some(), p.polynomial.is_some());
            let excess = worst_excess(&p, set, c, 400);
            assert!(
                excess <= SAMPLE_TOL,
                "{name}/{}: V(δ⁺) exceeds λV(δ) + μ by {excess:e}",
                set.fixed_point
            );
            line += &format!(" {} λ = {:.6}", set.fixed_point, c.lambda);
        }
        println!("{line}");
    }
}

fn refused(p: &Problem, c: Certificate) -> bool {
    match verify(p, c) {
        Ok(_) => false,
        Err(f) => f.iter().any(|f| f.condition == Condition::NotContracting),
    }
}

/// A claim faster than the law contracts, a rate of 1 or more, a negative
/// `μ`, or a polynomial claim without its SOS certificate (or with another
/// set's) is refused; the sampled check agrees that the faster claims are
/// false.
#[test]
fn claims_beyond_the_law_are_refused() {
    // Linear: λ below ‖A_cl‖²_P.
    let (p, cert) = load("linear2d");
    let c = cert.sets[1].contraction.clone().unwrap();
    let mut fast = cert.clone();
    fast.sets[1].contraction.as_mut().unwrap().lambda = c.lambda * 0.9;
    assert!(refused(&p, fast.clone()), "linear2d: λ lowered by 10 %");
    let claim = fast.sets[1].contraction.clone().unwrap();
    assert!(worst_excess(&p, &fast.sets[1], &claim, 400) > 0.0);
    for (what, lambda, mu) in [("λ = 1", 1.0, c.mu), ("μ < 0", c.lambda, -1e-3)] {
        let mut bad = cert.clone();
        let b = bad.sets[1].contraction.as_mut().unwrap();
        b.lambda = lambda;
        b.mu = mu;
        assert!(refused(&p, bad), "linear2d: {what}");
    }
    // Polynomial: the same Gram matrix cannot prove a faster rate.
    let (p, cert) = load("van_der_pol");
    let mut fast = cert.clone();
    fast.sets[0].contraction.as_mut().unwrap().lambda -= 0.3;
    assert!(refused(&p, fast.clone()), "van_der_pol: λ lowered by 0.3");
    let claim = fast.sets[0].contraction.clone().unwrap();
    assert!(worst_excess(&p, &fast.sets[0], &claim, 400) > 0.0);
    let mut bare = cert.clone();
    bare.sets[0].contraction.as_mut().unwrap().sos = None;
    assert!(refused(&p, bare), "van_der_pol: no SOS certificate");
    let mut other = cert.clone();
    other.sets[0].contraction = cert.sets[1].contraction.clone();
    other.sets[0].contraction.as_mut().unwrap().lambda = 0.5;
    assert!(
        refused(&p, other),
        "van_der_pol: another set's certificate at λ = 0.5"
    );
    // Linear dynamics with an SOS certificate is malformed.
    let (p, cert) = load("linear2d");
    let mut odd = cert.clone();
    odd.sets[0].contraction.as_mut().unwrap().sos = load("van_der_pol").1.sets[0]
        .contraction
        .clone()
        .unwrap()
        .sos;
    assert!(refused(&p, odd), "linear2d with an SOS certificate");
}

/// The arrival bound: `λᵗ + μ/(1 − λ) ≤ ε` at the returned `t` and not
/// before, and none below the floor `μ/(1 − λ)`.
#[test]
fn steps_within_is_the_smallest_sufficient_count() {
    for (lambda, mu, eps) in [(0.98, 1e-6, 0.01), (0.5, 0.0, 1e-3), (0.9, 1e-4, 0.5)] {
        let c = Contraction {
            lambda,
            mu,
            sos: None,
        };
        let t = c.steps_within(eps).unwrap();
        let bound = |t: usize| lambda.powi(t as i32) + mu / (1.0 - lambda);
        assert!(bound(t) <= eps, "λ = {lambda}: t = {t}");
        assert!(
            t == 0 || bound(t - 1) > eps,
            "λ = {lambda}: t = {t} is not the least"
        );
    }
    let c = Contraction {
        lambda: 0.98,
        mu: 1e-3,
        sos: None,
    };
    assert_eq!(
        c.steps_within(0.04),
        None,
        "below the floor μ/(1 − λ) = 0.05"
    );
    let c = Contraction {
        lambda: 1.0,
        mu: 0.0,
        sos: None,
    };
    assert_eq!(c.steps_within(0.5), None, "no contraction");
}

/// `q` as an exact rational.
fn exact(q: f64) -> num_rational::BigRational {
    num_rational::BigRational::from_float(q).unwrap()
}

/// The residual `r = A x̄ + B ū + c − x̄` and `rᵀPr`, in exact arithmetic
/// on the stored numbers.
fn exact_residual_norm2(p: &Problem, set: &CertifiedSet) -> num_rational::BigRational {
    use num_traits::Zero;
    let d = &p.discrete;
    let (n, m) = (d.a.nrows(), d.b.ncols());
    let r: Vec<_> = (0..n)
        .map(|i| {
            let mut v = exact(d.c[i]) - exact(set.center[i]);
            for j in 0..n {
                v += exact(d.a[(i, j)]) * exact(set.center[j]);
            }
            for j in 0..m {
                v += exact(d.b[(i, j)]) * exact(set.input[j]);
            }
            v
        })
        .collect();
    let mut q = num_rational::BigRational::zero();
    for i in 0..n {
        for j in 0..n {
            q += &r[i] * exact(set.x_inv[(i, j)]) * &r[j];
        }
    }
    q
}

/// The residual of a fixed point is rounding, and its f64 value proves
/// nothing about the exact one (on these 94 committed sets it happens to
/// lie above it; nothing made it so). The proven bound of `‖r‖_P` is never
/// below the exact value of the stored numbers, and `τ = ρ_bound²` proves
/// `τP − A_clᵀPA_cl ⪰ 0` in exact arithmetic (diagonal and determinant, on
/// the two-state specs).
#[test]
fn the_claims_bounds_hold_in_exact_arithmetic_where_the_f64_values_do_not() {
    use mpcbf_codegen::certify::contraction::linear_loop;
    let (mut below, mut sets, mut rho_checked) = (0, 0, 0);
    for spec in [
        "double_integrator",
        "double_integrator_auto",
        "linear2d",
        "maze",
    ] {
        let (p, cert) = load(spec);
        for set in &cert.sets {
            let l = linear_loop(&p, set).unwrap();
            let truth = exact_residual_norm2(&p, set);
            sets += 1;
            if exact(l.r_p * l.r_p) < truth {
                below += 1;
            }
            assert!(
                exact(l.r_p_bound * l.r_p_bound) >= truth,
                "{spec} {}: ‖r‖_P bound {} below the exact value",
                set.fixed_point,
                l.r_p_bound
            );
            // τ = ρ_bound² proves τP − A_clᵀPA_cl ⪰ 0 exactly.
            let tau = exact(l.rho_bound) * exact(l.rho_bound);
            let d = &p.discrete;
            // The exact PSD test below is written for two states.
            if d.a.nrows() != 2 {
                continue;
            }
            rho_checked += 1;
            let a_cl = |i: usize, j: usize| {
                (0..d.b.ncols()).fold(exact(d.a[(i, j)]), |acc, q| {
                    acc + exact(d.b[(i, q)]) * exact(set.k[(q, j)])
                })
            };
            let pm = |i: usize, j: usize| exact(set.x_inv[(i, j)]);
            let m = |i: usize, j: usize| {
                let mut s = &tau * pm(i, j);
                for a in 0..2 {
                    for b in 0..2 {
                        s -= a_cl(a, i) * pm(a, b) * a_cl(b, j);
                    }
                }
                s
            };
            let zero = exact(0.0);
            let det = m(0, 0) * m(1, 1) - m(0, 1) * m(1, 0);
            assert!(
                m(0, 0) >= zero && m(1, 1) >= zero && det >= zero,
                "{spec} {}: ρ bound {} is not proven exactly",
                set.fixed_point,
                l.rho_bound
            );
        }
    }
    assert!(
        rho_checked >= 3,
        "only {rho_checked} sets had their ρ bound checked"
    );
    eprintln!("f64 ‖r‖_P below the exact value on {below} of {sets} sets");
}

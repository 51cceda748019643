//! The gate: independent verification of a certificate in pure Rust, with
//! no solver. Nothing is emitted, and no certificate is reused, unless every
//! condition holds with a strictly positive margin.
//!
//! Every check is computed from `P = X⁻¹` and `K` exactly as they are
//! emitted and as the controller uses them; `X` is only compared with `P`.

use mpcbf_dsl::Problem;
use nalgebra::{DMatrix, DVector};

use crate::certify::certificate::{
    Certificate, CertifiedSet, Margins, Multiplier, Rate, Robust, SetFacts, Verified,
    unit_ball_volume,
};
use crate::certify::contraction;
use crate::certify::polynomial_loop;
use crate::certify::quadratic::{Quadratic, normalized_min_eig};
use crate::certify::robust_poly;

mod inputs;
use crate::certify::linalg::spd_inverse;
use crate::certify::sos;
use crate::certify::tube::{self, Tube};
use inputs::{failure_of, linear_inputs, terminal_inputs};

pub use crate::certify::certificate::MIN_MARGIN;

/// A condition that failed, naming the fixed point.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    /// The fixed point whose set failed (`*` for the whole certificate).
    pub fixed_point: String,
    /// Which condition.
    pub condition: Condition,
    /// The margin found (negative or too small), if one was computed.
    pub margin: Option<f64>,
}

/// The conditions verification checks, one variant each, so that callers
/// decide on the kind of a failure and never on its message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Condition {
    /// The certificate was made for another spec.
    #[error("the certificate is for spec {certificate} but the spec is {spec}")]
    SpecMismatch {
        /// The certificate's spec hash, shortened.
        certificate: String,
        /// The spec's hash, shortened.
        spec: String,
    },
    /// One set per fixed point is required, but for dropped `auto` points.
    #[error("{sets} sets for {fixed_points} fixed points")]
    SetCount {
        /// Sets in the certificate.
        sets: usize,
        /// Fixed points in the spec.
        fixed_points: usize,
    },
    /// The set's center or input is not the spec's fixed point.
    #[error("center or equilibrium input differ from fixed point `{0}` of the spec")]
    FixedPointMismatch(String),
    /// A matrix has the wrong shape, or a multiplier is missing.
    #[error("matrix dimensions do not match the spec")]
    Dimensions,
    /// A matrix entry is NaN or infinite.
    #[error("a matrix entry is not finite")]
    NotFinite,
    /// `P[i][j]` and `P[j][i]` are different floats.
    #[error("P = X⁻¹ is not exactly symmetric")]
    NotSymmetric,
    /// `P` has no Cholesky factor.
    #[error("P = X⁻¹ is not positive definite")]
    NotPositiveDefinite,
    /// The stored `X` is not the inverse of `P`.
    #[error("X and its stored inverse P disagree")]
    InverseMismatch,
    /// The Cholesky factor of `P` could not be inverted.
    #[error("the Cholesky factor of P is singular")]
    SingularFactor,
    /// The closed loop does not map the set into itself. Shrinking cannot
    /// help: the contraction does not depend on the set's size.
    #[error("the set is not invariant for the discretized closed loop")]
    NotInvariant,
    /// The set's contraction claim `V(δ⁺) ≤ λV(δ) + μ` is not proven
    /// (docs/certificate.md, "Contraction").
    #[error("the contraction claim of the local law is not proven")]
    NotContracting,
    /// Polynomial dynamics: the SOS certificate of invariance does not
    /// prove that the exact map under the local law keeps the set. A
    /// smaller set may pass: nonlinear terms shrink with it.
    #[error("the SOS certificate does not prove the set invariant for the polynomial closed loop")]
    NotInvariantSos,
    /// A robust set of polynomial dynamics has a polynomial law: its
    /// terminal input condition is proven for linear laws only.
    #[error("a robust set of polynomial dynamics needs a linear local law")]
    RobustLaw,
    /// A polynomial law that cannot be: terms of degree below 2 (those are
    /// `K`), the wrong number of variables, or a law on matrix dynamics.
    #[error("the polynomial local law is malformed")]
    MalformedLaw,
    /// An input whose equilibrium sits on its bound has feedback.
    #[error(
        "input `{0}` sits on its bound at the equilibrium but its feedback is not exactly zero"
    )]
    InputOnBound(String),
    /// An input leaves its bounds somewhere in the set.
    #[error("input `{0}` leaves its bounds inside the set")]
    InputBound(String),
    /// A polytopic input row is violated somewhere in the set.
    #[error("input constraint `{0}` is violated inside the set")]
    InputRow(String),
    /// The set leaves the safe set through a quadratic or affine constraint.
    #[error("the set leaves the safe set through `{0}`")]
    SafeSet(String),
    /// The SOS certificate of a polynomial constraint does not hold.
    #[error("the set leaves the safe set through `{0}` (SOS certificate)")]
    SafeSetSos(String),
    /// The certificate's disturbance box is not the spec's.
    #[error("the certificate is for another disturbance box than the spec's")]
    DisturbanceMismatch,
    /// The certificate's sampling gap is not the one the spec's
    /// `plant = continuous` proves (or it has one and the spec certifies
    /// its model).
    #[error("the certificate is for another sampling gap than the spec's plant has")]
    SamplingMismatch,
    /// The tube of the spec could not be built.
    #[error("{0}")]
    Tube(#[from] tube::TubeError),
    /// Some disturbance in `W` takes the local law out of the set.
    /// Shrinking cannot help: a smaller set only makes `W` relatively larger.
    #[error(
        "the set is not robustly invariant: some disturbance in W takes the local law out of it"
    )]
    NotRobustlyInvariant,
    /// A shifted plan that ended in the set can leave it after a disturbance.
    #[error("a shifted plan that ends in the set can leave it after a disturbance in W")]
    TerminalNotRobust,
    /// The local law at the last stage of a shifted plan can break the
    /// tightened bound of an input.
    #[error(
        "input `{0}` of the local law leaves its tightened bounds at the last stage of a shifted plan"
    )]
    InputTube(String),
    /// The same for a polytopic input row.
    #[error(
        "input constraint `{0}` of the local law breaks its tightening at the last stage of a shifted plan"
    )]
    InputRowTube(String),
}

impl Condition {
    /// Whether shrinking the set cannot help: invariance does not depend on
    /// the set's size, and robust invariance only gets harder.
    pub fn size_cannot_help(&self) -> bool {
        matches!(
            self,
            Condition::NotInvariant
                | Condition::NotRobustlyInvariant
                | Condition::TerminalNotRobust
                | Condition::Tube(_)
                | Condition::DisturbanceMismatch
                | Condition::SamplingMismatch
        )
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "fixed point `{}`: {}", self.fixed_point, self.condition)?;
        if let Some(m) = self.margin {
            write!(f, " (margin {m:.3e}, needs > {MIN_MARGIN:.0e})")?;
        }
        Ok(())
    }
}

/// Failures one per line, each indented by two spaces, for messages.
pub fn list(failures: &[Failure]) -> String {
    failures.iter().map(|f| format!("  {f}\n")).collect()
}

/// Verifies a whole certificate against the problem it claims to certify.
pub fn verify(problem: &Problem, cert: Certificate) -> Result<Verified<Certificate>, Vec<Failure>> {
    let mut failures = Vec::new();
    let general = |condition: Condition| Failure {
        fixed_point: "*".into(),
        condition,
        margin: None,
    };
    if cert.spec_sha256 != problem.spec_sha256 {
        failures.push(general(Condition::SpecMismatch {
            certificate: short(&cert.spec_sha256),
            spec: short(&problem.spec_sha256),
        }));
        return Err(failures);
    }
    // Every fixed point has its set, in order, except `auto` points the
    // certificate lists as dropped; nothing else may be dropped.
    let dropped = |name: &str| cert.dropped.iter().any(|d| d.fixed_point == name);
    let expected: Vec<&mpcbf_dsl::problem::FixedPoint> = problem
        .fixed_points
        .iter()
        .filter(|fp| !(fp.auto && dropped(&fp.name)))
        .collect();
    let known = |name: &str| {
        problem
            .fixed_points
            .iter()
            .any(|fp| fp.auto && fp.name == name)
    };
    if cert.sets.len() != expected.len() || !cert.dropped.iter().all(|d| known(&d.fixed_point)) {
        failures.push(general(Condition::SetCount {
            sets: cert.sets.len(),
            fixed_points: problem.fixed_points.len(),
        }));
        return Err(failures);
    }
    if cert.disturbance != problem.disturbance {
        failures.push(general(Condition::DisturbanceMismatch));
        return Err(failures);
    }
    // The tube is rebuilt here from the problem alone, on purpose: this is
    // the trust boundary, and what it builds is what the verified
    // certificate carries on to `lower` and the reports.
    let tube = match Tube::of(problem) {
        Ok(t) => t,
        Err(e) => {
            failures.push(general(Condition::Tube(e)));
            return Err(failures);
        }
    };
    let gap = tube
        .as_ref()
        .and_then(|t| t.sampling.as_ref().map(|g| g.model_gap()));
    if cert.sampling_gap != gap {
        failures.push(general(Condition::SamplingMismatch));
        return Err(failures);
    }
    let mut facts = Vec::with_capacity(cert.sets.len());
    for (set, fp) in cert.sets.iter().zip(expected) {
        if set.fixed_point != fp.name || set.center != fp.state || set.input != fp.input {
            failures.push(Failure {
                fixed_point: set.fixed_point.clone(),
                condition: Condition::FixedPointMismatch(fp.name.clone()),
                margin: None,
            });
            continue;
        }
        match verify_set(problem, tube.as_ref(), set) {
            Ok(f) => facts.push(f),
            Err(f) => failures.extend(f),
        }
    }
    if failures.is_empty() {
        Ok(Verified(cert, facts, tube))
    } else {
        Err(failures)
    }
}

/// The first twelve characters of a hash, for messages (by character: a
/// hand-edited certificate may hold anything).
fn short(h: &str) -> String {
    h.chars().take(12).collect()
}

/// Checks one set and returns its margins and size, all recomputed from
/// the stored `P` and `K`. With a tube (a spec with a disturbance), the
/// robust conditions of docs/robust.md are checked too, and containment is
/// checked for the inflated set against the tightened constraints.
pub fn verify_set(
    problem: &Problem,
    tube: Option<&Tube>,
    set: &CertifiedSet,
) -> Result<SetFacts, Vec<Failure>> {
    let x = well_formed(problem, set)?;
    match &problem.polynomial {
        Some(poly) => polynomial_set(problem, &poly.discrete, tube, set, &x),
        None => linear_set(problem, tube, set, &x),
    }
}

/// The stored numbers have the problem's shapes, are finite, `P` is
/// symmetric positive definite and agrees with the stored `X`, and a
/// polynomial law has only terms of degree ≥ 2: then `X = P⁻¹`, as
/// recomputed, is returned.
fn well_formed(problem: &Problem, set: &CertifiedSet) -> Result<DMatrix<f64>, Vec<Failure>> {
    let (n, m) = (problem.n(), problem.m());
    let fail = failure_of(set);
    let p = &set.x_inv;
    if p.shape() != (n, n)
        || set.x.shape() != (n, n)
        || set.k.shape() != (m, n)
        || set.multipliers.len() != problem.safe_set.len()
    {
        return Err(vec![fail(Condition::Dimensions, None)]);
    }
    if p.iter()
        .chain(set.k.iter())
        .chain(set.x.iter())
        .any(|v| !v.is_finite())
    {
        return Err(vec![fail(Condition::NotFinite, None)]);
    }
    if let Some(law) = &set.law {
        let well_formed = problem.polynomial.is_some()
            && law.len() == m
            && law.iter().all(|q| {
                q.nvars() == n && q.is_finite() && q.terms().all(|(mono, _)| mono.degree() >= 2)
            });
        if !well_formed {
            return Err(vec![fail(Condition::MalformedLaw, None)]);
        }
    }
    if (0..n).any(|i| (0..n).any(|j| p[(i, j)] != p[(j, i)])) {
        return Err(vec![fail(Condition::NotSymmetric, None)]);
    }
    let Some(x) = spd_inverse(p) else {
        return Err(vec![fail(Condition::NotPositiveDefinite, None)]);
    };
    // X is informational, but a certificate whose X and P disagree has been
    // edited or corrupted.
    let scale = set.x.amax().max(f64::MIN_POSITIVE);
    if (&x - &set.x).amax() > 1e-6 * scale {
        return Err(vec![fail(Condition::InverseMismatch, None)]);
    }
    Ok(x)
}

/// A set of polynomial dynamics: invariance and, for a polynomial law, the
/// inputs are SOS certificates on the exact map `map`; containment is the
/// same as for matrix dynamics.
fn polynomial_set(
    problem: &Problem,
    map: &mpcbf_dsl::problem::ControlAffine,
    tube: Option<&Tube>,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
) -> Result<SetFacts, Vec<Failure>> {
    let n = problem.n();
    let fail = failure_of(set);
    let p = &set.x_inv;
    let mut failures = Vec::new();
    let level = match (tube, set.level) {
        (None, None) => 1.0,
        (Some(_), Some(l)) if l > 0.0 && l < 1.0 => l,
        (Some(_), None) | (Some(_), Some(_)) => {
            return Err(vec![fail(Condition::NotRobustlyInvariant, None)]);
        }
        (None, Some(_)) => return Err(vec![fail(Condition::MalformedLaw, None)]),
    };
    if tube.is_some() && set.law.is_some() {
        return Err(vec![fail(Condition::RobustLaw, None)]);
    }
    let (invariance, inputs, input_rows) =
        verify_polynomial(problem, map, set, x, level, &mut failures)?;
    let robust = tube.map(|t| {
        // `‖δ⁺ + w‖_P ≤ ρ + ‖w‖_P` with `ρ = √level` rounded up.
        let rho = crate::certify::interval::up(level.sqrt() * (1.0 + 1e-15));
        let zero = DVector::zeros(n);
        let backup = 1.0 - rho - tube::max_norm(p, &zero, &t.disturbance);
        if !(backup > MIN_MARGIN) {
            failures.push(fail(Condition::NotRobustlyInvariant, Some(backup)));
        }
        let drift = robust_poly::terminal_generators(map, t, set, x);
        let terminal = 1.0 - rho - tube::max_norm(p, &zero, &drift);
        if !(terminal > MIN_MARGIN) {
            failures.push(fail(Condition::TerminalNotRobust, Some(terminal)));
        }
        let (terminal_inputs, terminal_rows) = terminal_inputs(problem, t, set, x, &mut failures);
        Robust {
            backup,
            terminal,
            inflation: tube::max_norm(p, &zero, &t.last_box),
            terminal_inputs,
            terminal_rows,
        }
    });
    let safe_set = containment(problem, tube, robust.as_ref(), set, x, &mut failures);
    let rate = contraction::verify(problem, set, None).unwrap_or_else(|m| {
        failures.push(fail(Condition::NotContracting, Some(m)));
        None
    });
    let margins = Margins {
        invariance,
        inputs,
        input_rows,
        safe_set,
        robust,
    };
    finish(n, p, fail, failures, margins, rate)
}

/// A set of matrix dynamics under the linear law `u = ū + K δ`.
fn linear_set(
    problem: &Problem,
    tube: Option<&Tube>,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
) -> Result<SetFacts, Vec<Failure>> {
    let n = problem.n();
    let fail = failure_of(set);
    let p = &set.x_inv;
    let mut failures = Vec::new();
    // Invariance of the exact discretized model under u = ū + K δ:
    // δ⁺ = r + A_cl δ with the equilibrium residual r, so the set maps into
    // itself when ρ + ‖r‖_P ≤ 1, ρ the contraction of A_cl in the P-norm.
    let Some(contraction::LinearLoop {
        a_cl,
        residual: r,
        rho,
        r_p,
        rho_bound,
        r_p_bound,
    }) = contraction::linear_loop(problem, set)
    else {
        return Err(vec![fail(Condition::SingularFactor, None)]);
    };
    let invariance = 1.0 - rho - r_p;
    if !(invariance > MIN_MARGIN) {
        failures.push(fail(Condition::NotInvariant, Some(invariance)));
    }

    let (inputs, input_rows) = linear_inputs(problem, set, x, &mut failures);

    // The robust conditions (docs/robust.md), and the inflation that
    // containment below is checked with.
    let robust = tube.map(|t| {
        let backup = 1.0 - rho - tube::max_norm(p, &r, &t.disturbance);
        if !(backup > MIN_MARGIN) {
            failures.push(fail(Condition::NotRobustlyInvariant, Some(backup)));
        }
        let zero = DVector::zeros(n);
        let terminal = 1.0
            - rho
            - tube::max_norm(p, &r, &(&a_cl * &t.terminal))
            - tube::max_norm(p, &zero, &(&a_cl * t.terminal_box()));
        if !(terminal > MIN_MARGIN) {
            failures.push(fail(Condition::TerminalNotRobust, Some(terminal)));
        }
        let inflation = tube::max_norm(p, &zero, &t.last_box);
        let (terminal_inputs, terminal_rows) = terminal_inputs(problem, t, set, x, &mut failures);
        Robust {
            backup,
            terminal,
            inflation,
            terminal_inputs,
            terminal_rows,
        }
    });

    let safe_set = containment(problem, tube, robust.as_ref(), set, x, &mut failures);
    // The rate is claimed on the proven bounds: `μ` must cover the exact
    // residual, which rounding can hide from its f64 value.
    let rate =
        contraction::verify(problem, set, Some((rho_bound, r_p_bound))).unwrap_or_else(|m| {
            failures.push(fail(Condition::NotContracting, Some(m)));
            None
        });
    finish(
        n,
        p,
        fail,
        failures,
        Margins {
            invariance,
            inputs,
            input_rows,
            safe_set,
            robust,
        },
        rate,
    )
}

/// Containment in every safe-set constraint: of the set itself, or with
/// a disturbance, of the set inflated by `1 + s` in the constraint
/// tightened by `2 κ_N` (docs/robust.md). Failures are appended.
fn containment(
    problem: &Problem,
    tube: Option<&Tube>,
    robust: Option<&Robust>,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
    failures: &mut Vec<Failure>,
) -> Vec<f64> {
    let p = &set.x_inv;
    let fail = failure_of(set);
    let mut safe_set = Vec::with_capacity(problem.safe_set.len());
    for (c, mult) in problem.safe_set.iter().zip(&set.multipliers) {
        let Some(q) = Quadratic::around(&c.g, &set.center) else {
            // Validation refuses a disturbance with polynomials of degree
            // above 2, and the tube would have failed above.
            let margin = match mult {
                Multiplier::Sos { s_factor, gram } => {
                    crate::certify::sos::margin(&c.g.shift(&set.center), p, s_factor, gram)
                }
                _ => f64::NAN,
            };
            if !(margin > MIN_MARGIN) {
                failures.push(fail(Condition::SafeSetSos(c.source.clone()), Some(margin)));
            }
            safe_set.push(margin);
            continue;
        };
        let q = match (tube, robust) {
            (Some(t), Some(rb)) => robust_quadratic(&q, t, rb.inflation, safe_set.len()),
            _ => q,
        };
        let margin = match mult {
            Multiplier::Halfspace if q.is_affine() => {
                q.c - 2.0 * (q.b.transpose() * x * &q.b)[(0, 0)].max(0.0).sqrt()
            }
            Multiplier::SLemma { lambda } if *lambda >= 0.0 && lambda.is_finite() => {
                normalized_min_eig(&q.s_lemma(p, *lambda), p, q.c)
            }
            _ => f64::NAN,
        };
        if !(margin > MIN_MARGIN) {
            failures.push(fail(Condition::SafeSet(c.source.clone()), Some(margin)));
        }
        safe_set.push(margin);
    }
    safe_set
}

/// The facts of a set whose checks are all done, or its failures.
fn finish(
    n: usize,
    p: &DMatrix<f64>,
    fail: impl Fn(Condition, Option<f64>) -> Failure,
    failures: Vec<Failure>,
    margins: Margins,
    contraction: Option<Rate>,
) -> Result<SetFacts, Vec<Failure>> {
    let Some((log_det, semi_axes)) = shape_of(p) else {
        return Err(vec![fail(Condition::NotPositiveDefinite, None)]);
    };
    if failures.is_empty() {
        Ok(SetFacts {
            margins,
            log_det,
            volume: unit_ball_volume(n) * libm::exp(log_det / 2.0),
            semi_axes,
            contraction,
        })
    } else {
        Err(failures)
    }
}

/// Invariance and input bounds of a set of polynomial dynamics, from its
/// SOS certificates (docs/certificate.md, "Polynomial dynamics"): the
/// margins of invariance, per input, and per polytopic row. A linear law
/// keeps the closed-form input check of matrix dynamics. Failed conditions
/// are appended; only malformed data is an early error.
fn verify_polynomial(
    problem: &Problem,
    map: &mpcbf_dsl::problem::ControlAffine,
    set: &CertifiedSet,
    x: &DMatrix<f64>,
    level: f64,
    failures: &mut Vec<Failure>,
) -> Result<(f64, Vec<f64>, Vec<f64>), Vec<Failure>> {
    let p = &set.x_inv;
    let fail = failure_of(set);
    let law = polynomial_loop::law(&set.k, set.law.as_deref());
    let next = polynomial_loop::deviation_map(map, &set.center, &set.input, &law);
    let q = polynomial_loop::level_polynomial(&next, p, level);
    let invariance = match &set.invariance {
        Some(c) => sos::proven_margin(
            &q,
            p,
            &c.s_factor,
            &c.gram,
            sos::degree_for(q.value.degree()),
            MIN_MARGIN,
        ),
        None => f64::NAN,
    };
    if !(invariance > MIN_MARGIN) {
        failures.push(fail(Condition::NotInvariantSos, Some(invariance)));
    }
    let (inputs, input_rows) = if set.law.is_none() {
        linear_inputs(problem, set, x, failures)
    } else {
        let polys = polynomial_loop::input_polynomials(problem, &law, &set.input);
        if set.input_certificates.len() != polys.len() {
            return Err(vec![fail(Condition::Dimensions, None)]);
        }
        let margins: Vec<f64> = polys
            .iter()
            .zip(&set.input_certificates)
            .map(|(q, c)| {
                // An equilibrium on its bound leaves `±κ_i`, which must be
                // exactly zero: then the bound holds exactly.
                if q.value.is_zero() {
                    return 0.0;
                }
                sos::proven_margin(
                    q,
                    p,
                    &c.s_factor,
                    &c.gram,
                    sos::degree_for(q.value.degree()),
                    MIN_MARGIN,
                )
            })
            .collect();
        let mut inputs = Vec::with_capacity(problem.m());
        for (i, b) in problem.input_bounds.iter().enumerate() {
            let (lo, hi) = (margins[2 * i], margins[2 * i + 1]);
            let exact = |v: f64, q: &crate::certify::rigor::Tracked| v == 0.0 && q.value.is_zero();
            for (v, q) in [(lo, &polys[2 * i]), (hi, &polys[2 * i + 1])] {
                if !(v > MIN_MARGIN || exact(v, q)) {
                    let on_bound = (b.upper - set.input[i]).min(set.input[i] - b.lower) == 0.0;
                    let what = if on_bound {
                        Condition::InputOnBound(b.input.clone())
                    } else {
                        Condition::InputBound(b.input.clone())
                    };
                    failures.push(fail(what, Some(v)));
                }
            }
            inputs.push(lo.min(hi));
        }
        let mut input_rows = Vec::with_capacity(problem.input_rows.len());
        for (r, row) in problem.input_rows.iter().enumerate() {
            let k = 2 * problem.m() + r;
            let v = margins[k];
            if !(v > MIN_MARGIN || (v == 0.0 && polys[k].value.is_zero())) {
                failures.push(fail(Condition::InputRow(row.source.clone()), Some(v)));
            }
            input_rows.push(v);
        }
        (inputs, input_rows)
    };
    Ok((invariance, inputs, input_rows))
}

/// Safe-set row `i` around a set's center as a robust set must satisfy
/// it: inflated by `1 + inflation`, tightened by `2 κ_{N,i}` (the
/// `½ ēᵀ|H|ē` of the tube's last stage plus the curvature bound of the
/// tightened check, which are equal; see docs/robust.md).
pub fn robust_quadratic(q: &Quadratic, tube: &Tube, inflation: f64, i: usize) -> Quadratic {
    let kappa = tube.safe[tube.horizon()][i];
    tube::inflated(q, inflation, 2.0 * kappa)
}

/// `log det X` and the semi-axes of `{δ : δᵀ P δ ≤ 1}`, from `P`.
pub fn shape_of(p: &DMatrix<f64>) -> Option<(f64, Vec<f64>)> {
    let e = nalgebra::SymmetricEigen::try_new((p + p.transpose()) * 0.5, f64::EPSILON, 10_000)?;
    if e.eigenvalues.iter().any(|l| !(*l > 0.0)) {
        return None;
    }
    let mut axes: Vec<f64> = e.eigenvalues.iter().map(|l| 1.0 / l.sqrt()).collect();
    axes.sort_by(|a, b| b.total_cmp(a));
    let log_det = -e.eigenvalues.iter().map(|&l| libm::log(l)).sum::<f64>();
    Some((log_det, axes))
}

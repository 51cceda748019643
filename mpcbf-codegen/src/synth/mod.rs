//! Build-time synthesis of one control barrier function per fixed point.
//!
//! For fixed point `x̄_j` with equilibrium input `ū_j`, the CBF is
//! `h_j(x) = 1 − (x − x̄_j)ᵀ X_j⁻¹ (x − x̄_j)` and the local law is
//! `u = ū_j + K_j (x − x̄_j)` (paper Statement 1, `z(x) = x`). The passes:
//!
//! 1. `baseline`: the standard max-log-det LMI with each obstacle replaced
//!    by its supporting halfspace and every other quadratic by an inscribed
//!    ball. One SDP.
//! 2. `refine`: alternation between the S-lemma multipliers (a 1-D concave
//!    search per constraint, no solver) and the shape (one SDP with the
//!    exact S-lemma conditions, convex parts linearized at the previous
//!    shape). Each shape step is feasible at the previous shape, so the
//!    volume never decreases; at most [`Options::max_rounds`] SDPs.
//! 3. `certify`: `K = Y X⁻¹`, `P = X⁻¹`, exact zeros where an equilibrium
//!    input sits on its bound, best multipliers for `P`, then verification
//!    (`crate::verify`), shrinking the set by an explicit factor until every
//!    margin is strictly positive.
//!
//! Nothing leaves this module unverified: the result is a
//! `Verified<Certificate>`.

pub mod affine;
pub mod lmi;
pub mod parallel;
pub mod poly;
pub mod sdp;
pub mod sos_matrix;
pub mod sos_sdp;

use std::time::{Duration, Instant};

use mpcbf_dsl::Problem;
use mpcbf_dsl::model::Time;
use nalgebra::{DMatrix, DVector};

use crate::certificate::Sos;
use crate::certificate::{
    CERTIFICATE_FORMAT, Certificate, CertifiedSet, Invariance, Multiplier, Verified,
};
use crate::closed_loop;
use crate::quadratic::Quadratic;
use crate::synth_linalg::spd_inverse;
use crate::tube::{self, Tube};
use crate::verify::{self, Failure};
use lmi::{Containment, RobustLmi, Step};
use poly::PolyStep;
use sdp::Outcome;

/// Synthesis settings; every field has a documented default.
#[derive(Debug, Clone)]
pub struct Options {
    /// The invariance condition imposed. Default: discrete time, on the
    /// exact discretized model.
    pub invariance: Invariance,
    /// Contraction margin `ε` in `A_clᵀ P A_cl ⪯ (1 − ε) P`. It keeps the
    /// verified invariance margin well above solver accuracy. Default 1e-6.
    pub epsilon: f64,
    /// Most shape SDPs in the refinement. Default 8.
    pub max_rounds: usize,
    /// Refinement stops when `log det X` grows by less than this. Default 1e-4.
    pub tolerance: f64,
    /// Most shrink retries. The semi-axes are scaled by `1 − 10⁻⁷`,
    /// `1 − 10⁻⁶`, … `1 − 10⁻²`, then by a further 0.98 per retry, because
    /// a solver answer is usually infeasible only at the solver's accuracy.
    /// Default 40 (down to ≈ 0.45 of the size).
    pub max_shrinks: usize,
    /// Skip the refinement and return the baseline (for comparisons).
    pub baseline_only: bool,
    /// Polynomial dynamics: the degree of the feedback `Y(δ)`, so the
    /// local law `v = Y(δ) X⁻¹ δ` has degree one more. 0 (the default) is a
    /// linear law; matrix dynamics ignore it.
    pub feedback_degree: u32,
    /// Threads the fixed points' syntheses run on; 0 (the default) takes
    /// [`parallel::THREADS_VAR`] or else every core. The certificate is the
    /// same for any number.
    pub threads: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            invariance: Invariance::Discrete,
            epsilon: 1e-6,
            max_rounds: 8,
            tolerance: 1e-4,
            max_shrinks: 40,
            baseline_only: false,
            feedback_degree: 0,
            threads: 0,
        }
    }
}

/// Why a fixed point could not be given a verified set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SynthError {
    /// The SDP has no solution: e.g. unstabilizable, or no admissible input.
    #[error("fixed point `{fixed_point}`: no invariant set exists: {reason}")]
    Infeasible {
        /// The fixed point.
        fixed_point: String,
        /// What the solver said and what it likely means.
        reason: String,
    },
    /// The solver did not reach a trustworthy solution.
    #[error("fixed point `{fixed_point}`: {reason}")]
    Solver {
        /// The fixed point.
        fixed_point: String,
        /// Its status.
        reason: String,
    },
    /// The spec asks for something synthesis does not support.
    #[error("fixed point `{fixed_point}`: {reason}")]
    Unsupported {
        /// The fixed point.
        fixed_point: String,
        /// What.
        reason: String,
    },
    /// The solver's answer failed independent verification even after
    /// shrinking.
    #[error("verification failed:\n{}", verify::list(.0))]
    Verification(Vec<Failure>),
}

/// What synthesis measured for one set, beyond the certificate: how the
/// set was found, not what it guarantees (that is [`crate::certificate::SetFacts`]).
#[derive(Debug, Clone)]
pub struct SetReport {
    /// `log det X` of the baseline (obstacles as halfspaces).
    pub baseline_log_det: f64,
    /// Shape SDPs solved, baseline included.
    pub sdps: usize,
    /// The factor the semi-axes were shrunk by after the solver so that
    /// every margin became strictly positive (1 if none was needed).
    pub shrink: f64,
    /// Wall time.
    pub elapsed: Duration,
}

/// Synthesizes and verifies one set per fixed point.
pub fn synthesize(
    problem: &Problem,
    opts: &Options,
) -> Result<(Verified<Certificate>, Vec<SetReport>), SynthError> {
    let mut sets = Vec::new();
    let mut reports = Vec::new();
    let tube = Tube::of(problem).map_err(|e| SynthError::Unsupported {
        fixed_point: "*".into(),
        reason: e.to_string(),
    })?;
    if problem.polynomial.is_some() && tube.is_some() {
        return Err(SynthError::Unsupported {
            fixed_point: "*".into(),
            reason: "a disturbance bound with polynomial dynamics is not supported".into(),
        });
    }
    let one = |j: usize| {
        let t0 = Instant::now();
        let out = match &tube {
            None if problem.polynomial.is_some() => synthesize_polynomial(problem, j, opts),
            None => synthesize_one(problem, j, opts, None, None),
            Some(t) => synthesize_robust(problem, j, opts, t),
        };
        out.map(|(set, report)| {
            (
                set,
                SetReport {
                    elapsed: t0.elapsed(),
                    ..report
                },
            )
        })
    };
    let mut dropped = Vec::new();
    for (fp, out) in problem.fixed_points.iter().zip(parallel::map(
        opts.threads,
        problem.fixed_points.len(),
        one,
    )) {
        match out {
            Ok((set, report)) => {
                sets.push(set);
                reports.push(report);
            }
            // An `auto` point without a set is reported, not fatal.
            Err(e) if fp.auto => dropped.push(crate::certificate::Dropped {
                fixed_point: fp.name.clone(),
                // One line: the reasons are listed in summaries and
                // build warnings.
                reason: e
                    .to_string()
                    .lines()
                    .map(str::trim)
                    .filter(|l| !l.is_empty())
                    .collect::<Vec<_>>()
                    .join(" "),
            }),
            Err(e) => return Err(e),
        }
    }
    let cert = Certificate {
        format_version: CERTIFICATE_FORMAT,
        tool_version: env!("CARGO_PKG_VERSION").to_string(),
        spec_sha256: problem.spec_sha256.clone(),
        invariance: opts.invariance,
        disturbance: problem.disturbance.clone(),
        sets,
        dropped,
    };
    verify::verify(problem, cert)
        .map(|v| (v, reports))
        .map_err(SynthError::Verification)
}

/// A safe-set constraint seen from the center.
#[derive(Clone)]
enum Shape {
    /// Degree ≤ 2.
    Quad(Quadratic),
    /// Degree 3–4, certified by SOS; in shape steps it is represented by the
    /// largest ball around the center that has a certificate.
    Poly {
        q: mpcbf_dsl::Polynomial,
        radius: f64,
    },
}

#[derive(Clone)]
struct Data {
    name: String,
    /// The constraints the shape steps see: the safe set's, or with a
    /// disturbance, the inflated and tightened ones.
    shapes: Vec<Shape>,
    /// The safe set's constraints around the center, as written.
    originals: Vec<Shape>,
    room: Vec<f64>,
    rows: Vec<(DVector<f64>, f64)>,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    robust: Option<RobustLmi>,
    /// With polynomial dynamics: the polynomial conditions of the step.
    poly: Option<PolyStep>,
}

fn prepare(problem: &Problem, j: usize, opts: &Options) -> Result<Data, SynthError> {
    let fp = &problem.fixed_points[j];
    let name = fp.name.clone();
    let mut shapes = Vec::with_capacity(problem.safe_set.len());
    for c in &problem.safe_set {
        let value = c.g.eval(&fp.state);
        if !(value > 0.0) {
            return Err(SynthError::Infeasible {
                fixed_point: name,
                reason: format!("it is not strictly inside `{}` (g = {value:.3e})", c.source),
            });
        }
        match Quadratic::around(&c.g, &fp.state) {
            Some(q) => shapes.push(Shape::Quad(q)),
            None => {
                let q = c.g.shift(&fp.state);
                let radius = sos_sdp::inner_radius(&q);
                if !(radius > 0.0) {
                    return Err(SynthError::Infeasible {
                        fixed_point: name,
                        reason: format!(
                            "no SOS certificate of `{}` exists for any ball around it",
                            c.source
                        ),
                    });
                }
                shapes.push(Shape::Poly { q, radius });
            }
        }
    }
    let room: Vec<f64> = problem
        .input_bounds
        .iter()
        .zip(&fp.input)
        .map(|(b, u)| (b.upper - u).min(u - b.lower))
        .collect();
    if let Some(i) = room.iter().position(|r| *r < 0.0) {
        return Err(SynthError::Infeasible {
            fixed_point: name,
            reason: format!(
                "its equilibrium input {} is outside its bounds",
                problem.inputs[i]
            ),
        });
    }
    let ubar = DVector::from_column_slice(&fp.input);
    let rows = problem
        .input_rows
        .iter()
        .map(|r| {
            let a = DVector::from_column_slice(&r.coeffs);
            let room = r.upper - a.dot(&ubar);
            (a, room)
        })
        .collect();
    let (a, b) = match (opts.invariance, &problem.polynomial) {
        // The linearization at the fixed point: what the stabilizability
        // test and the linear first guess of the region see.
        (Invariance::Discrete, Some(poly)) => {
            closed_loop::linearization(&poly.discrete, &fp.state, &fp.input)
        }
        (Invariance::Continuous, Some(_)) => {
            return Err(SynthError::Unsupported {
                fixed_point: name,
                reason: "the continuous-time condition is for matrix dynamics only".into(),
            });
        }
        (Invariance::Discrete, None) => (problem.discrete.a.clone(), problem.discrete.b.clone()),
        (Invariance::Continuous, None) => {
            if problem.dynamics.time != Time::Continuous {
                return Err(SynthError::Unsupported {
                    fixed_point: name,
                    reason: "the continuous-time condition needs continuous-time dynamics".into(),
                });
            }
            (
                problem.dynamics.model.a.clone(),
                problem.dynamics.model.b.clone(),
            )
        }
    };
    if let Some(mode) = unstabilizable_mode(&a, &b, &room, opts.invariance) {
        return Err(SynthError::Infeasible {
            fixed_point: name,
            reason: format!(
                "the mode with eigenvalue {mode} of the model is not stabilizable by the inputs that have room to move \
                 (inputs whose equilibrium sits on a bound get no feedback)"
            ),
        });
    }
    Ok(Data {
        name,
        originals: shapes.clone(),
        shapes,
        room,
        rows,
        a,
        b,
        robust: None,
        poly: problem.polynomial.as_ref().map(|poly| {
            let (a, b) = closed_loop::factorization(&poly.discrete, &fp.state, &fp.input);
            PolyStep {
                a,
                b,
                region: DMatrix::identity(fp.state.len(), fp.state.len()),
                degree: opts.feedback_degree,
                contraction: POLY_CONTRACTION,
            }
        }),
    })
}

/// The solver's shape: `X`, `Y` (`Y(0)` for a polynomial feedback) and the
/// higher terms `Y_β` of a polynomial feedback.
struct Solved {
    x: DMatrix<f64>,
    y: DMatrix<f64>,
    higher: Vec<(mpcbf_dsl::Monomial, DMatrix<f64>)>,
}

fn solve(d: &Data, opts: &Options, containment: &[Containment]) -> Result<Solved, SynthError> {
    let step = Step {
        a: &d.a,
        b: &d.b,
        invariance: opts.invariance,
        epsilon: opts.epsilon,
        input_room: &d.room,
        rows: &d.rows,
        containment,
        robust: d.robust.as_ref(),
        poly: d.poly.as_ref(),
    };
    let built = lmi::build(&step);
    match built.program.solve() {
        Outcome::Solved(v) => {
            let x = built.x.eval(&v);
            Ok(Solved {
                x: (&x + x.transpose()) * 0.5,
                y: built.y.eval(&v),
                higher: built.higher.iter().map(|(m, y)| (m.clone(), y.eval(&v))).collect(),
            })
        }
        Outcome::Infeasible => Err(SynthError::Infeasible {
            fixed_point: d.name.clone(),
            reason: "the LMIs are infeasible: the fixed point cannot be stabilized with the feedback the input \
                     bounds allow (an input on its bound gets no feedback), or it is unstabilizable"
                .into(),
        }),
        Outcome::Failed(s) => Err(SynthError::Solver {
            fixed_point: d.name.clone(),
            reason: format!("the SDP solver did not converge to a trusted solution ({s}); the problem may be ill-conditioned, e.g. dt so small that A_d ≈ I"),
        }),
    }
}

/// An eigenvalue `λ` of `A` that is not stable (see below) and that the free inputs cannot
/// move (PBH test: `rank [A − λI, B_free] < n`), if there is one. Without
/// it no invariant ellipsoid with a contracting linear law exists.
fn unstabilizable_mode(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    room: &[f64],
    time: Invariance,
) -> Option<String> {
    let n = a.nrows();
    let free: Vec<usize> = (0..b.ncols()).filter(|&i| room[i] > 0.0).collect();
    let bf = DMatrix::from_fn(n, free.len(), |i, j| b[(i, free[j])]);
    let schur = nalgebra::Schur::try_new(a.clone(), f64::EPSILON, 10_000)?;
    for l in schur.complex_eigenvalues().iter() {
        // Discrete time: modes on or outside the unit circle must be moved.
        // Continuous time (the comparison option, non-strict like the
        // paper's condition): modes in the open right half-plane.
        let stable = match time {
            Invariance::Discrete => l.norm() < 1.0 - 1e-12,
            Invariance::Continuous => l.re <= 0.0,
        };
        if stable {
            continue;
        }
        // The complex matrix [A − λI, B] as the real [[Re, −Im], [Im, Re]].
        let k = n + free.len();
        let mut m = DMatrix::zeros(2 * n, 2 * k);
        for i in 0..n {
            for j in 0..n {
                let re = a[(i, j)] - if i == j { l.re } else { 0.0 };
                let im = if i == j { -l.im } else { 0.0 };
                m[(i, j)] = re;
                m[(i, k + j)] = -im;
                m[(n + i, j)] = im;
                m[(n + i, k + j)] = re;
            }
            for j in 0..free.len() {
                m[(i, n + j)] = bf[(i, j)];
                m[(n + i, k + n + j)] = bf[(i, j)];
            }
        }
        let sv = m.singular_values();
        let tol = 1e-10 * sv.max().max(1.0);
        if sv.iter().filter(|s| **s > tol).count() < 2 * n {
            return Some(if l.im == 0.0 {
                format!("{:.6}", l.re)
            } else {
                format!("{:.6}{:+.6}i", l.re, l.im)
            });
        }
    }
    None
}

/// The largest radius of a ball around the center inside `q ≥ 0`, found by
/// bisection on the exact S-lemma test.
fn inner_radius(q: &Quadratic) -> f64 {
    let n = q.q.nrows();
    let fits = |r: f64| q.best_multiplier(&(DMatrix::identity(n, n) / (r * r))).1 > 0.0;
    let mut hi = 1.0;
    while fits(hi) && hi < 1e12 {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..60 {
        let mid = (lo + hi) / 2.0;
        if fits(mid) { lo = mid } else { hi = mid }
    }
    lo
}

/// The baseline treatment of every constraint: [`baseline_containment`]
/// for degree ≤ 2, the largest certified ball for degree 3–4.
fn baseline(shapes: &[Shape]) -> Vec<Containment> {
    shapes
        .iter()
        .map(|s| match s {
            Shape::Quad(q) => baseline_containment(q),
            Shape::Poly { radius, .. } => Containment::Ball { radius: *radius },
        })
        .collect()
}

/// The baseline treatment of a constraint: exact for halfspaces, the
/// supporting halfspace for a convex obstacle (`Q ⪰ 0`, the unsafe side is
/// convex), and an inscribed ball otherwise.
fn baseline_containment(q: &Quadratic) -> Containment {
    if q.is_affine() {
        return Containment::Halfspace {
            b: q.b.clone(),
            c: q.c,
        };
    }
    let convex = crate::synth_linalg::min_eig(&q.q) >= 0.0;
    if convex && q.b.norm() > 0.0 {
        // Follow the steepest descent of q from the center to the obstacle's
        // boundary; the tangent plane there supports the obstacle.
        let dir = -&q.b;
        let qa = (dir.transpose() * &q.q * &dir)[(0, 0)];
        let qb = 2.0 * q.b.dot(&dir);
        let disc = qb * qb - 4.0 * qa * q.c;
        if disc >= 0.0 && qa > 0.0 {
            let t = (-qb - disc.sqrt()) / (2.0 * qa);
            if t > 0.0 {
                let p = &dir * t;
                let grad = (&q.q * &p + &q.b) * 2.0;
                // Halfspace grad·(δ − p) ≥ 0, i.e. 2 bₕᵀδ + cₕ ≥ 0.
                return Containment::Halfspace {
                    b: &grad / 2.0,
                    c: -grad.dot(&p),
                };
            }
        }
    }
    Containment::Ball {
        radius: inner_radius(q),
    }
}

/// One set from prepared data (or data prepared here): the baseline shape,
/// then the S-lemma refinement.
fn synthesize_one(
    problem: &Problem,
    j: usize,
    opts: &Options,
    data: Option<&Data>,
    tube: Option<&Tube>,
) -> Result<(CertifiedSet, SetReport), SynthError> {
    let prepared;
    let d = match data {
        Some(d) => d,
        None => {
            prepared = prepare(problem, j, opts)?;
            &prepared
        }
    };
    let solved = solve(d, opts, &baseline(&d.shapes))?;
    // The baseline is certified like any other shape, so the comparison
    // with the refined set is between verified volumes.
    let mut best = certify(problem, j, d, tube, &solved, opts)?;
    let baseline_log_det = best.log_det;
    let mut sdps = 1;
    let has_quadratics = d
        .shapes
        .iter()
        .any(|s| matches!(s, Shape::Quad(q) if !q.is_affine()));
    if !opts.baseline_only && has_quadratics {
        for _ in 1..opts.max_rounds {
            // Linearize at the last *verified* shape: it is strictly
            // feasible, so the next SDP has an interior and can only grow.
            let containment: Vec<Containment> = d
                .shapes
                .iter()
                .map(|s| match s {
                    Shape::Quad(q) if q.is_affine() => Containment::Halfspace {
                        b: q.b.clone(),
                        c: q.c,
                    },
                    Shape::Quad(q) => {
                        let (lambda, _) = q.best_multiplier(&best.set.x_inv);
                        Containment::SLemma {
                            quad: q.clone(),
                            lambda,
                            x_k: best.set.x.clone(),
                        }
                    }
                    Shape::Poly { radius, .. } => Containment::Ball { radius: *radius },
                })
                .collect();
            sdps += 1;
            let Ok(solved) = solve(d, opts, &containment) else {
                break;
            };
            let Ok(next) = certify(problem, j, d, tube, &solved, opts) else {
                break;
            };
            let gain = next.log_det - best.log_det;
            if !(gain > 0.0) {
                break;
            }
            best = next;
            if gain < opts.tolerance {
                break;
            }
        }
    }
    let report = SetReport {
        baseline_log_det,
        sdps,
        shrink: best.shrink,
        elapsed: Duration::ZERO,
    };
    Ok((best.set, report))
}

/// A set that passed verification, with the size refinement compares and
/// the shrink factor it took.
struct Candidate {
    set: CertifiedSet,
    log_det: f64,
    shrink: f64,
}

/// Turns a solver shape into a verified set, shrinking it if needed.
fn certify(
    problem: &Problem,
    j: usize,
    d: &Data,
    tube: Option<&Tube>,
    solved: &Solved,
    opts: &Options,
) -> Result<Candidate, SynthError> {
    let (x, y) = (&solved.x, &solved.y);
    let fp = &problem.fixed_points[j];
    let Some(p0) = spd_inverse(x) else {
        return Err(SynthError::Solver {
            fixed_point: d.name.clone(),
            reason: "the solver's X is not positive definite".into(),
        });
    };
    let mut k = y * &p0;
    // Where the equilibrium input sits on a bound the SDP forced Y_i = 0 up
    // to solver accuracy; make it exact so the bound holds exactly.
    for (i, r) in d.room.iter().enumerate() {
        if *r == 0.0 {
            k.row_mut(i).fill(0.0);
        }
    }
    // A polynomial feedback's higher terms, `κ₂(δ) = Σ_β δ^β Y_β X⁻¹ δ`.
    // The law is a function of δ and does not change when the set shrinks.
    let mut law = poly::higher_law(&solved.higher, &p0, &d.room);
    // A polynomial law's solver noise (terms 10⁻¹² below the largest of
    // their input's law, e.g. what symmetry makes zero) is dropped, so the
    // law reviewers read has no dust; verification checks the law as
    // stored, so this is exact.
    if problem.polynomial.is_some() {
        snap_law(&mut k, &mut law);
    }
    let mut last = Vec::new();
    for attempt in 0..=opts.max_shrinks {
        let scale = shrink_factor(attempt);
        let s2 = scale * scale;
        let p = exact_symmetric(&(&p0 / s2));
        let xs = spd_inverse(&p).unwrap_or_else(|| x * s2);
        // With a disturbance, the multipliers certify the set inflated by
        // its own `1 + s` (as verification computes it) in the tightened
        // constraints.
        let inflation = tube.map(|t| tube::max_norm(&p, &DVector::zeros(p.nrows()), &t.last_box));
        let multipliers: Vec<Multiplier> = d
            .originals
            .iter()
            .enumerate()
            .map(|(i, s)| match s {
                Shape::Quad(q) if q.is_affine() => Multiplier::Halfspace,
                Shape::Quad(q) => Multiplier::SLemma {
                    lambda: match (tube, inflation) {
                        (Some(t), Some(s)) => verify::robust_quadratic(q, t, s, i),
                        _ => q.clone(),
                    }
                    .best_multiplier(&p)
                    .0,
                },
                Shape::Poly { q, .. } => match sos_sdp::certificate(q, &p) {
                    Some((s_factor, gram, _)) => Multiplier::Sos { s_factor, gram },
                    // No certificate: verification fails and the set shrinks.
                    None => Multiplier::Sos {
                        s_factor: DMatrix::zeros(0, 0),
                        gram: DMatrix::zeros(0, 0),
                    },
                },
            })
            .collect();
        let mut set = CertifiedSet {
            fixed_point: fp.name.clone(),
            center: fp.state.clone(),
            input: fp.input.clone(),
            x: xs,
            x_inv: p,
            k: k.clone(),
            multipliers,
            law: law.clone(),
            invariance: None,
            input_certificates: Vec::new(),
        };
        if let Some(poly) = &problem.polynomial {
            poly_certificates(problem, &poly.discrete, &mut set);
        }
        match verify::verify_set(problem, tube, &set) {
            Ok(facts) => {
                return Ok(Candidate {
                    set,
                    log_det: facts.log_det,
                    shrink: scale,
                });
            }
            Err(f) => {
                // Shrinking cannot help invariance, which does not depend on
                // the size of the set, nor robust invariance.
                if f.iter().any(|x| x.condition.size_cannot_help()) {
                    return Err(SynthError::Verification(f));
                }
                last = f;
            }
        }
    }
    Err(SynthError::Verification(last))
}

/// Sets to zero every gain and law coefficient below `10⁻¹²` times the
/// largest of its input's, and drops a law left without terms.
fn snap_law(k: &mut DMatrix<f64>, law: &mut Option<Vec<mpcbf_dsl::Polynomial>>) {
    for i in 0..k.nrows() {
        let law_max = law
            .as_ref()
            .and_then(|l| l.get(i))
            .map_or(0.0, |p| p.terms().map(|(_, c)| c.abs()).fold(0.0, f64::max));
        let scale = k.row(i).amax().max(law_max);
        let floor = 1e-12 * scale;
        for v in k.row_mut(i).iter_mut() {
            if v.abs() < floor {
                *v = 0.0;
            }
        }
        if let Some(p) = law.as_mut().and_then(|l| l.get_mut(i)) {
            let mut kept = mpcbf_dsl::Polynomial::zero(p.nvars());
            for (m, c) in p.terms() {
                if c.abs() >= floor {
                    kept.add_term(m.clone(), c);
                }
            }
            *p = kept;
        }
    }
    if law.as_ref().is_some_and(|l| l.iter().all(|p| p.is_zero())) {
        *law = None;
    }
}

/// The semi-axis scale of the `attempt`-th verification try.
fn shrink_factor(attempt: usize) -> f64 {
    match attempt {
        0 => 1.0,
        1..=6 => 1.0 - 10f64.powi(attempt as i32 - 8),
        _ => 0.99 * 0.98f64.powi(attempt as i32 - 6),
    }
}

/// Symmetrizes so that `P[i][j]` and `P[j][i]` are the same float.
fn exact_symmetric(p: &DMatrix<f64>) -> DMatrix<f64> {
    // Float addition is commutative, so both halves get the same bits.
    let n = p.nrows();
    DMatrix::from_fn(n, n, |i, j| (p[(i, j)] + p[(j, i)]) / 2.0)
}

/// Contractions `λ` the robust search tries: `‖A_cl‖_P ≤ λ` leaves
/// `1 − λ` of the set's radius for the disturbance.
const ROBUST_CONTRACTIONS: [f64; 11] = [
    0.5, 0.7, 0.8, 0.9, 0.95, 0.97, 0.98, 0.99, 0.995, 0.998, 0.999,
];

/// Inflations the robust search tries, as multiples of the natural guess
/// `(1 − λ)·max‖e‖/max‖w‖` (the last error box's size over the
/// disturbance's, times the disturbance's share of the set's radius).
const ROBUST_INFLATIONS: [f64; 3] = [0.5, 1.0, 2.0];

/// Vertices beyond which the robust search refuses (2⁸ per vertex set).
const MAX_SYNTH_GENERATORS: usize = 8;

/// Synthesis of a robust set (docs/robust.md): a grid over the contraction
/// `λ` and the inflation `s`, one baseline SDP each; the best verified
/// shape is then refined as in the nominal case.
fn synthesize_robust(
    problem: &Problem,
    j: usize,
    opts: &Options,
    t: &Tube,
) -> Result<(CertifiedSet, SetReport), SynthError> {
    let base = prepare(problem, j, opts)?;
    for g in [&t.disturbance, &t.terminal, &t.last_box] {
        if g.ncols() > MAX_SYNTH_GENERATORS {
            return Err(SynthError::Unsupported {
                fixed_point: base.name.clone(),
                reason: format!(
                    "robust synthesis enumerates the vertices of the disturbance box, which needs it to enter at most {MAX_SYNTH_GENERATORS} states"
                ),
            });
        }
    }
    let fp = &problem.fixed_points[j];
    let d = &problem.discrete;
    let r = &d.a * DVector::from_column_slice(&fp.state)
        + &d.b * DVector::from_column_slice(&fp.input)
        + DVector::from_column_slice(&d.c)
        - DVector::from_column_slice(&fp.state);
    let zero = DVector::zeros(problem.n());
    let w = tube::vertices(&r, &t.disturbance);
    let terminal = tube::vertices(&zero, &t.terminal);
    let last_box = tube::vertices(&zero, &t.last_box);
    let size = |v: &[DVector<f64>]| v.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let ratio =
        size(&last_box) / size(&tube::vertices(&zero, &t.disturbance)).max(f64::MIN_POSITIVE);
    let last = t.horizon() - 1;
    // The largest verified log det so far, and the data that gave it.
    let mut best: Option<f64> = None;
    let mut last_error = None;
    let quick = Options {
        baseline_only: true,
        ..opts.clone()
    };
    let mut chosen = None;
    for &lambda in &ROBUST_CONTRACTIONS {
        for &factor in &ROBUST_INFLATIONS {
            let s = ratio * (1.0 - lambda) * factor;
            let data = match robust_data(&base, t, last, lambda, s, &w, &terminal, &last_box) {
                Ok(data) => data,
                Err(e) => {
                    last_error = Some(e);
                    continue;
                }
            };
            match synthesize_one(problem, j, &quick, Some(&data), Some(t)) {
                Ok((set, _)) => {
                    let log_det = verify::shape_of(&set.x_inv).map_or(f64::NEG_INFINITY, |s| s.0);
                    if best.is_none_or(|b| log_det > b) {
                        best = Some(log_det);
                        chosen = Some(data);
                    }
                }
                Err(e) => last_error = Some(e),
            }
        }
    }
    let Some(data) = chosen else {
        return Err(last_error.unwrap_or_else(|| SynthError::Infeasible {
            fixed_point: base.name.clone(),
            reason: "no robust set was found".into(),
        }));
    };
    let (set, mut report) = synthesize_one(problem, j, opts, Some(&data), Some(t))?;
    report.sdps += ROBUST_CONTRACTIONS.len() * ROBUST_INFLATIONS.len();
    Ok((set, report))
}

/// The data of one robust shape step: the inflated, tightened containment
/// constraints and the rooms of the inputs, which must also hold for the
/// local law at the last stage of a shifted plan.
#[allow(clippy::too_many_arguments)]
fn robust_data(
    base: &Data,
    t: &Tube,
    last: usize,
    lambda: f64,
    s: f64,
    w: &[DVector<f64>],
    terminal: &[DVector<f64>],
    last_box: &[DVector<f64>],
) -> Result<Data, SynthError> {
    let no_room = |what: &str| SynthError::Infeasible {
        fixed_point: base.name.clone(),
        reason: format!(
            "the tube's tightening leaves {what} no room at the last stage of a plan: the disturbance is too large for this horizon and input bound"
        ),
    };
    let kappa = &t.safe[t.horizon()];
    let mut shapes = Vec::with_capacity(base.originals.len());
    for (i, shape) in base.originals.iter().enumerate() {
        let Shape::Quad(q) = shape else {
            return Err(SynthError::Unsupported {
                fixed_point: base.name.clone(),
                reason: "a disturbance needs safe-set polynomials of degree at most 2".into(),
            });
        };
        let q2 = tube::inflated(q, s, 2.0 * kappa[i]);
        if !(q2.c > 0.0) {
            return Err(SynthError::Infeasible {
                fixed_point: base.name.clone(),
                reason:
                    "the fixed point is closer to the edge of the safe set than the tube is wide"
                        .into(),
            });
        }
        shapes.push(Shape::Quad(q2));
    }
    let tighten = |room: f64, spent: f64, what: &str| -> Result<f64, SynthError> {
        if room == 0.0 {
            // An input on its bound gets no feedback; the tube must not
            // spend any of it either.
            return if spent == 0.0 {
                Ok(0.0)
            } else {
                Err(no_room(what))
            };
        }
        let left = room - spent;
        if left <= 0.0 {
            return Err(no_room(what));
        }
        Ok(room.min(lambda * left))
    };
    let room = base
        .room
        .iter()
        .zip(&t.inputs[last])
        .enumerate()
        .map(|(i, (room, spent))| tighten(*room, *spent, &format!("input {}", i + 1)))
        .collect::<Result<Vec<_>, _>>()?;
    let rows = base
        .rows
        .iter()
        .zip(&t.rows[last])
        .map(|((a, room), spent)| Ok((a.clone(), tighten(*room, *spent, "an input row")?)))
        .collect::<Result<Vec<_>, SynthError>>()?;
    Ok(Data {
        shapes,
        room,
        rows,
        robust: Some(RobustLmi {
            lambda,
            disturbance: w.to_vec(),
            terminal: terminal.to_vec(),
            last_box: last_box.to_vec(),
            inflation: s,
        }),
        ..base.clone()
    })
}

/// `λ` of the polynomial invariance condition, `δ⁺ᵀX⁻¹δ⁺ ≤ λ δᵀX⁻¹δ` on
/// the region: a strict decrease leaves the scalar SOS certificate of the
/// stored set (which verification checks) a margin of `1 − λ` at the
/// boundary.
const POLY_CONTRACTION: f64 = 0.98;

/// The regions the polynomial search tries, as multiples `γ` of the
/// linearization's set: the conditions hold on `{δᵀ X_lin⁻¹ δ ≤ γ}`, and
/// the set must lie inside it. Large regions see more of the nonlinearity;
/// small ones cap the set. Tried from large to small.
const POLY_REGIONS: [f64; 12] = [
    4.0, 2.0, 1.0, 0.5, 0.25, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001,
];

/// Bisection steps between the best region of the grid and the failed one
/// above it.
const POLY_BISECTIONS: usize = 5;

/// Synthesis for polynomial dynamics (docs/certificate.md, "Polynomial
/// dynamics"): the linearization's set gives the shape of the region; a
/// search over its size `γ` solves the polynomial shape step on each
/// (stopping once the verified volume falls after a success), and the best
/// verified set is then refined with the exact S-lemma containment.
fn synthesize_polynomial(
    problem: &Problem,
    j: usize,
    opts: &Options,
) -> Result<(CertifiedSet, SetReport), SynthError> {
    let base = prepare(problem, j, opts)?;
    let linear = Data {
        poly: None,
        ..base.clone()
    };
    let x_lin = solve(&linear, opts, &baseline(&linear.shapes))?.x;
    let quick = Options {
        baseline_only: true,
        ..opts.clone()
    };
    let mut sdps = 1;
    let mut attempt = |gamma: f64| -> Result<(f64, Data), SynthError> {
        sdps += 1;
        let region = spd_inverse(&(&x_lin * gamma)).ok_or_else(|| SynthError::Solver {
            fixed_point: base.name.clone(),
            reason: "the linearization's set is degenerate".into(),
        })?;
        let mut data = base.clone();
        if let Some(p) = data.poly.as_mut() {
            p.region = exact_symmetric(&region);
        }
        let (set, _) = synthesize_one(problem, j, &quick, Some(&data), None)?;
        let log_det = verify::shape_of(&set.x_inv).map_or(f64::NEG_INFINITY, |s| s.0);
        Ok((log_det, data))
    };
    // The grid, large to small, stopping once the volume falls after a
    // success; `above` is the smallest region that failed before it.
    let mut best: Option<(f64, f64, Data)> = None;
    let mut above: Option<f64> = None;
    let mut last_error = None;
    for gamma in POLY_REGIONS {
        match attempt(gamma) {
            Ok((log_det, data)) => match &best {
                Some((b, _, _)) if log_det <= *b => break,
                _ => best = Some((log_det, gamma, data)),
            },
            Err(e) => {
                if best.is_some() {
                    break;
                }
                above = Some(gamma);
                last_error = Some(e);
            }
        }
    }
    // Between the best region and the failed one above it, the boundary is
    // found by bisection in log scale.
    if let (Some(mut lo), Some(mut hi)) = (best.as_ref().map(|b| b.1), above) {
        for _ in 0..POLY_BISECTIONS {
            let mid = (lo * hi).sqrt();
            match attempt(mid) {
                Ok((log_det, data)) if best.as_ref().is_none_or(|b| log_det > b.0) => {
                    best = Some((log_det, mid, data));
                    lo = mid;
                }
                Ok(_) => break,
                Err(_) => hi = mid,
            }
        }
    }
    let best = best.map(|(l, _, d)| (l, d));
    let Some((_, data)) = best else {
        return Err(last_error.unwrap_or_else(|| SynthError::Infeasible {
            fixed_point: base.name.clone(),
            reason: "no invariant set was found for the polynomial dynamics".into(),
        }));
    };
    let (set, mut report) = synthesize_one(problem, j, opts, Some(&data), None)?;
    report.sdps += sdps;
    Ok((set, report))
}

/// The SOS certificates of a set of polynomial dynamics: invariance of
/// the exact map under the set's law, and, for a polynomial law, its input
/// constraints. Where the solver finds none, the certificate is left empty
/// and verification fails, so the set shrinks.
fn poly_certificates(
    problem: &Problem,
    map: &mpcbf_dsl::model::ControlAffine,
    set: &mut CertifiedSet,
) {
    let p = &set.x_inv;
    let empty = || Sos {
        s_factor: DMatrix::zeros(0, 0),
        gram: DMatrix::zeros(0, 0),
    };
    let find = |q: &mpcbf_dsl::Polynomial| -> Sos {
        let d = crate::sos::degree_for(q.degree());
        match sos_sdp::certificate_of_degree(q, p, d) {
            Some((s_factor, gram, _)) => Sos { s_factor, gram },
            None => empty(),
        }
    };
    let law = closed_loop::law(&set.k, set.law.as_deref());
    let next = closed_loop::deviation_map(map, &set.center, &set.input, &law);
    let q = closed_loop::invariance_polynomial(&next, p);
    set.invariance = Some(find(&q.value));
    if set.law.is_some() {
        set.input_certificates = closed_loop::input_polynomials(problem, &law, &set.input)
            .iter()
            .map(|q| {
                if q.value.is_zero() {
                    empty()
                } else {
                    find(&q.value)
                }
            })
            .collect();
    }
}

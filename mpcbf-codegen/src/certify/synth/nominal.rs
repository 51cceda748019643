//! The nominal program: one set per fixed point of linear dynamics, the
//! baseline LMI, the refinement rounds and the certify-and-shrink loop.

use std::time::Duration;

use mpcbf_dsl::Problem;
use mpcbf_dsl::problem::Time;
use nalgebra::{DMatrix, DVector};

use super::lmi::{Containment, RobustLmi, Step};
use super::polynomial_certificates::{POLY_CONTRACTION, poly_certificates};
use super::polynomial_lmi::PolyStep;
use super::sdp::Outcome;
use super::{Cause, Options, SetReport, lmi, polynomial_lmi, sos_sdp};
use crate::certify::certificate::{CertifiedSet, Invariance, Multiplier};
use crate::certify::linalg::spd_inverse;
use crate::certify::polynomial_loop;
use crate::certify::quadratic::Quadratic;
use crate::certify::tube::{self, Tube};
use crate::certify::verify::{self};

/// A safe-set constraint seen from the center.
#[derive(Clone)]
pub(super) enum Shape {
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
pub(super) struct Data {
    /// The constraints the shape steps see: the safe set's, or with a
    /// disturbance, the inflated and tightened ones.
    pub(super) shapes: Vec<Shape>,
    /// The safe set's constraints around the center, as written.
    pub(super) originals: Vec<Shape>,
    pub(super) room: Vec<f64>,
    pub(super) rows: Vec<(DVector<f64>, f64)>,
    pub(super) a: DMatrix<f64>,
    pub(super) b: DMatrix<f64>,
    pub(super) robust: Option<RobustLmi>,
    /// With polynomial dynamics: the polynomial conditions of the step.
    pub(super) poly: Option<PolyStep>,
}

pub(super) fn prepare(problem: &Problem, j: usize, opts: &Options) -> Result<Data, Cause> {
    let fp = &problem.fixed_points[j];
    let mut shapes = Vec::with_capacity(problem.safe_set.len());
    for c in &problem.safe_set {
        let value = c.g.eval(&fp.state);
        if !(value > 0.0) {
            return Err(Cause::NotInside {
                constraint: c.source.clone(),
                value,
            });
        }
        match Quadratic::around(&c.g, &fp.state) {
            Some(q) => shapes.push(Shape::Quad(q)),
            None => {
                let q = c.g.shift(&fp.state);
                let radius = sos_sdp::inner_radius(&q);
                if !(radius > 0.0) {
                    return Err(Cause::NoSosBall {
                        constraint: c.source.clone(),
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
        return Err(Cause::InputOutsideBounds {
            input: problem.inputs[i].clone(),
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
            polynomial_loop::linearization(&poly.discrete, &fp.state, &fp.input)
        }
        (Invariance::Continuous, Some(_)) => {
            return Err(Cause::Unsupported(
                "the continuous-time condition is for matrix dynamics only".into(),
            ));
        }
        (Invariance::Discrete, None) => (problem.discrete.a.clone(), problem.discrete.b.clone()),
        (Invariance::Continuous, None) => {
            if problem.dynamics.time != Time::Continuous {
                return Err(Cause::Unsupported(
                    "the continuous-time condition needs continuous-time dynamics".into(),
                ));
            }
            (
                problem.dynamics.model.a.clone(),
                problem.dynamics.model.b.clone(),
            )
        }
    };
    if let Some(mode) = unstabilizable_mode(&a, &b, &room, opts.invariance) {
        // Told apart by the same test with every input free: a mode that
        // some input could move but only one on its bound does.
        let all = vec![1.0; room.len()];
        return Err(match unstabilizable_mode(&a, &b, &all, opts.invariance) {
            Some(mode) => Cause::Unstabilizable { mode },
            None => Cause::InputOnBound {
                mode,
                inputs: room
                    .iter()
                    .zip(&problem.inputs)
                    .filter(|(r, _)| **r == 0.0)
                    .map(|(_, name)| name.clone())
                    .collect(),
            },
        });
    }
    Ok(Data {
        originals: shapes.clone(),
        shapes,
        room,
        rows,
        a,
        b,
        robust: None,
        poly: problem.polynomial.as_ref().map(|poly| {
            let (a, b) = polynomial_loop::factorization(&poly.discrete, &fp.state, &fp.input);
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
pub(super) struct Solved {
    pub(super) x: DMatrix<f64>,
    pub(super) y: DMatrix<f64>,
    pub(super) higher: Vec<(mpcbf_dsl::Monomial, DMatrix<f64>)>,
    /// Whether the solver reached its requested accuracy. A reduced-accuracy
    /// baseline is still certified (verification decides); refinement
    /// stops at one.
    pub(super) accurate: bool,
}

pub(super) fn solve(
    d: &Data,
    opts: &Options,
    containment: &[Containment],
) -> Result<Solved, Cause> {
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
    let (v, accurate) = match built.program.solve() {
        Outcome::Solved(v) => (v, true),
        Outcome::Inaccurate(v) => (v, false),
        Outcome::Infeasible => return Err(Cause::Infeasible),
        Outcome::Failed(s) => return Err(Cause::Solver { status: s }),
    };
    let x = built.x.eval(&v);
    Ok(Solved {
        accurate,
        x: (&x + x.transpose()) * 0.5,
        y: built.y.eval(&v),
        higher: built
            .higher
            .iter()
            .map(|(m, y)| (m.clone(), y.eval(&v)))
            .collect(),
    })
}

/// An eigenvalue `λ` of `A` that is not stable (see below) and that the free inputs cannot
/// move (PBH test: `rank [A − λI, B_free] < n`), if there is one. Without
/// it no invariant ellipsoid with a contracting linear law exists.
pub(super) fn unstabilizable_mode(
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
            Invariance::Discrete => nalgebra::ComplexField::modulus(*l) < 1.0 - 1e-12,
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
        // A decomposition that does not converge proves nothing: the mode
        // counts as one the inputs cannot move.
        let rank = m.try_svd(false, false, f64::EPSILON, 10_000).map(|svd| {
            let sv = svd.singular_values;
            let tol = 1e-10 * sv.max().max(1.0);
            sv.iter().filter(|s| **s > tol).count()
        });
        if rank.is_none_or(|r| r < 2 * n) {
            let num = mpcbf_dsl::display::num;
            return Some(if l.im == 0.0 {
                num(l.re)
            } else {
                format!(
                    "{}{}{}i",
                    num(l.re),
                    if l.im < 0.0 { "" } else { "+" },
                    num(l.im)
                )
            });
        }
    }
    None
}

/// The largest radius of a ball around the center inside `q ≥ 0`, found by
/// bisection on the exact S-lemma test.
pub(super) fn inner_radius(q: &Quadratic) -> f64 {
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
pub(super) fn baseline(shapes: &[Shape]) -> Vec<Containment> {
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
pub(super) fn baseline_containment(q: &Quadratic) -> Containment {
    if q.is_affine() {
        return Containment::Halfspace {
            b: q.b.clone(),
            c: q.c,
        };
    }
    let convex = crate::certify::linalg::min_eig(&q.q) >= 0.0;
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
pub(super) fn synthesize_one(
    problem: &Problem,
    j: usize,
    opts: &Options,
    data: Option<&Data>,
    tube: Option<&Tube>,
) -> Result<(CertifiedSet, SetReport), Cause> {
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
            if !solved.accurate {
                break;
            }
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
pub(super) struct Candidate {
    pub(super) set: CertifiedSet,
    pub(super) log_det: f64,
    pub(super) shrink: f64,
}

/// Turns a solver shape into a verified set, shrinking it if needed.
pub(super) fn certify(
    problem: &Problem,
    j: usize,
    d: &Data,
    tube: Option<&Tube>,
    solved: &Solved,
    opts: &Options,
) -> Result<Candidate, Cause> {
    let (x, y) = (&solved.x, &solved.y);
    let fp = &problem.fixed_points[j];
    let Some(p0) = spd_inverse(x) else {
        return Err(Cause::Solver {
            status: "the solver's X is not positive definite".into(),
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
    let mut law = polynomial_lmi::higher_law(&solved.higher, &p0, &d.room);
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
            level: None,
            input_certificates: Vec::new(),
            contraction: None,
        };
        if let Some(poly) = &problem.polynomial {
            poly_certificates(problem, &poly.discrete, tube, &mut set);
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
                    return Err(Cause::Verification(f));
                }
                last = f;
            }
        }
    }
    Err(Cause::Verification(last))
}

/// Sets to zero every gain and law coefficient below `10⁻¹²` times the
/// largest of its input's, and drops a law left without terms.
pub(super) fn snap_law(k: &mut DMatrix<f64>, law: &mut Option<Vec<mpcbf_dsl::Polynomial>>) {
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
pub(super) fn shrink_factor(attempt: usize) -> f64 {
    match attempt {
        0 => 1.0,
        1..=6 => 1.0 - 10f64.powi(attempt as i32 - 8),
        _ => 0.99 * 0.98f64.powi(attempt as i32 - 6),
    }
}

/// Symmetrizes so that `P[i][j]` and `P[j][i]` are the same float.
pub(super) fn exact_symmetric(p: &DMatrix<f64>) -> DMatrix<f64> {
    // Float addition is commutative, so both halves get the same bits.
    let n = p.nrows();
    DMatrix::from_fn(n, n, |i, j| (p[(i, j)] + p[(j, i)]) / 2.0)
}

/// Vertices beyond which the robust search refuses (2⁸ per vertex set).
pub(super) const MAX_SYNTH_GENERATORS: usize = 8;

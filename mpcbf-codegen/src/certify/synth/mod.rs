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
//!    (`crate::certify::verify`), shrinking the set by an explicit factor until every
//!    margin is strictly positive.
//!
//! Nothing leaves this module unverified: the result is a
//! `Verified<Certificate>`.

pub mod affine;
mod causes;
pub mod contraction_claims;
pub mod lmi;
mod nominal;
pub mod parallel;
mod polynomial;
mod polynomial_certificates;
pub mod polynomial_lmi;
mod robust;
use nominal::synthesize_one;
use polynomial::synthesize_polynomial;
use robust::synthesize_robust;
pub mod sdp;
pub mod sos_matrix;
pub mod sos_sdp;

use std::time::{Duration, Instant};

use mpcbf_dsl::Problem;

use crate::certify::certificate::{CERTIFICATE_FORMAT, Certificate, Invariance, Verified};
use crate::certify::tube::Tube;
use crate::certify::verify;

pub(crate) use causes::diagnostic;
pub use causes::{Cause, SynthError, SynthFailure};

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
    /// `parallel::THREADS_VAR` or else every core. The certificate is the
    /// same for any number.
    pub threads: usize,
    /// Called with `(done, total)` fixed points after each set is
    /// synthesized (from whichever thread finished it), so a front door
    /// can show progress. Default none. It only observes: the certificate
    /// is the same with or without it.
    pub progress: Option<ProgressHook>,
    /// The most time the search for the largest disturbance a failed
    /// robust point passes (E1004) takes per point; it stops after the
    /// probe that passes the limit and reports the scale found so far.
    /// Default 30 s.
    pub search_limit: std::time::Duration,
    /// Called with a line of news about slow work (each probe of the
    /// E1004 search, with its time). Default none; observe-only, like
    /// `progress`.
    pub notice: Option<NoticeHook>,
}

/// A synthesis progress callback ([`Options::progress`]).
#[derive(Clone)]
pub struct ProgressHook(pub std::sync::Arc<dyn Fn(usize, usize) + Send + Sync>);

/// A callback for news about slow work ([`Options::notice`]).
#[derive(Clone)]
pub struct NoticeHook(pub std::sync::Arc<dyn Fn(&str) + Send + Sync>);

impl std::fmt::Debug for NoticeHook {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("NoticeHook")
    }
}

impl std::fmt::Debug for ProgressHook {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ProgressHook")
    }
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
            progress: None,
            search_limit: std::time::Duration::from_secs(30),
            notice: None,
        }
    }
}

/// What synthesis measured for one set, beyond the certificate: how the
/// set was found, not what it guarantees (that is [`crate::certify::certificate::SetFacts`]).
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
///
/// Every named fixed point is tried; if any gets no set, the error lists
/// each of them with its cause. An `auto` point without a set is dropped
/// with its reason (docs/routing.md).
pub fn synthesize(
    problem: &Problem,
    opts: &Options,
) -> Result<(Verified<Certificate>, Vec<SetReport>), SynthError> {
    let mut sets = Vec::new();
    let mut reports = Vec::new();
    let tube =
        Tube::of(problem).map_err(|e| SynthError::one(None, Cause::Unsupported(e.to_string())))?;
    let total = problem.fixed_points.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let one = |j: usize| {
        let out = synthesize_point(problem, j, opts, tube.as_ref());
        if let Some(ProgressHook(hook)) = &opts.progress {
            hook(
                done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1,
                total,
            );
        }
        out
    };
    let mut dropped = Vec::new();
    let mut failures = Vec::new();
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
            Err(cause) if fp.auto => dropped.push(crate::certify::certificate::Dropped {
                fixed_point: fp.name.clone(),
                // One line: the reasons are listed in summaries and
                // build warnings.
                reason: cause
                    .to_string()
                    .lines()
                    .map(str::trim)
                    .filter(|l| !l.is_empty())
                    .collect::<Vec<_>>()
                    .join(" "),
            }),
            Err(cause) => failures.push(SynthFailure {
                fixed_point: Some(fp.name.clone()),
                cause,
            }),
        }
    }
    if !failures.is_empty() {
        return Err(SynthError { failures });
    }
    // How fast each law contracts its set, proven once the sets are final.
    for set in &mut sets {
        set.contraction = contraction_claims::claim(problem, set);
    }
    let cert = Certificate {
        format_version: CERTIFICATE_FORMAT,
        tool_version: env!("CARGO_PKG_VERSION").to_string(),
        spec_sha256: problem.spec_sha256.clone(),
        invariance: opts.invariance,
        disturbance: problem.disturbance.clone(),
        sampling_gap: tube
            .as_ref()
            .and_then(|t| t.sampling.as_ref().map(|g| g.model_gap())),
        sets,
        dropped,
    };
    verify::verify(problem, cert)
        .map(|v| (v, reports))
        .map_err(|f| verification_error(problem, f))
}

/// The set of fixed point `j`, by the program of the spec's kind (nominal,
/// polynomial or robust), timed.
fn synthesize_point(
    problem: &Problem,
    j: usize,
    opts: &Options,
    tube: Option<&Tube>,
) -> Result<(crate::certify::certificate::CertifiedSet, SetReport), Cause> {
    let t0 = Instant::now();
    let out = match tube {
        None if problem.polynomial.is_some() => synthesize_polynomial(problem, j, opts, None),
        None => synthesize_one(problem, j, opts, None, None),
        Some(t) => robust_one(problem, j, opts, t).map_err(|cause| {
            if problem.fixed_points[j].auto {
                cause
            } else {
                robust_cause(problem, j, opts, cause)
            }
        }),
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
}

/// The robust program of the dynamics' kind, after the one check that no
/// shape can fix: a last error box that crowds the fixed point out.
fn robust_one(
    problem: &Problem,
    j: usize,
    opts: &Options,
    t: &Tube,
) -> Result<(crate::certify::certificate::CertifiedSet, SetReport), Cause> {
    let crowded = crate::certify::tube::crowding(problem, t, j);
    if !crowded.is_empty() {
        return Err(Cause::TubeTooWide {
            last_box: t.state[t.horizon()].clone(),
            crowded,
            shares: Box::new(t.shares()),
        });
    }
    if problem.polynomial.is_some() {
        synthesize_polynomial(problem, j, opts, Some(t))
    } else {
        synthesize_robust(problem, j, opts, t)
    }
}

/// A whole certificate's failures, one [`SynthFailure`] per fixed point.
fn verification_error(problem: &Problem, failures: Vec<verify::Failure>) -> SynthError {
    let mut out: Vec<SynthFailure> = Vec::new();
    for f in failures {
        let point = problem
            .fixed_points
            .iter()
            .any(|p| p.name == f.fixed_point)
            .then(|| f.fixed_point.clone());
        match out.iter_mut().find(|o| o.fixed_point == point) {
            Some(SynthFailure {
                cause: Cause::Verification(list),
                ..
            }) => list.push(f),
            _ => out.push(SynthFailure {
                fixed_point: point,
                cause: Cause::Verification(vec![f]),
            }),
        }
    }
    SynthError { failures: out }
}

/// The most states for which a failed robust point's largest passing
/// disturbance is searched: each probe is a robust search of its own.
const BISECT_MAX_STATES: usize = 6;

/// A named point's robust search failed in its programs: said as a
/// disturbance too large, with the largest scale of the box in
/// `[1/64, 1]` that passes (bisection, six quick searches), when the
/// system is small enough for that to be cheap. Causes that no smaller
/// disturbance changes are kept.
fn robust_cause(problem: &Problem, j: usize, opts: &Options, cause: Cause) -> Cause {
    if !matches!(
        cause,
        Cause::Infeasible | Cause::Solver { .. } | Cause::Verification(_)
    ) {
        return cause;
    }
    let Some(w) = &problem.disturbance else {
        return cause;
    };
    let half_width = w.half_width();
    if problem.n() > BISECT_MAX_STATES {
        return Cause::DisturbanceTooLarge {
            largest: None,
            half_width,
            stopped: None,
        };
    }
    let start = std::time::Instant::now();
    let name = &problem.fixed_points[j].name;
    let tell = |probe: usize, scale: f64, passed: bool| {
        if let Some(hook) = &opts.notice {
            (hook.0)(&format!(
                "`{name}`: the disturbance scaled by {} {} (probe {probe} of 6 for the largest box that passes, {:.1} s)",
                crate::display::num(scale),
                if passed { "passes" } else { "fails" },
                start.elapsed().as_secs_f64()
            ));
        }
    };
    let quick = Options {
        baseline_only: true,
        threads: 1,
        ..opts.clone()
    };
    let scaled = |scale: f64| {
        let mut p = problem.clone();
        if let Some(d) = p.disturbance.as_mut() {
            d.lower.iter_mut().for_each(|v| *v *= scale);
            d.upper.iter_mut().for_each(|v| *v *= scale);
        }
        p
    };
    let passes = |scale: f64| {
        let p = scaled(scale);
        matches!(Tube::of(&p), Ok(Some(t)) if robust_one(&p, j, &quick, &t).is_ok())
    };
    let (mut lo, mut hi) = (1.0 / 64.0, 1.0);
    let first = passes(lo);
    tell(1, lo, first);
    let over = || start.elapsed() >= opts.search_limit;
    if !first {
        return Cause::DisturbanceTooLarge {
            largest: None,
            half_width,
            stopped: None,
        };
    }
    let mut stopped = None;
    for probe in 2..=6 {
        if over() {
            stopped = Some(opts.search_limit.as_secs_f64());
            break;
        }
        let mid = 0.5 * (lo + hi);
        let ok = passes(mid);
        tell(probe, mid, ok);
        if ok {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Cause::DisturbanceTooLarge {
        largest: Some((lo, half_width.iter().map(|m| m * lo).collect())),
        half_width,
        stopped,
    }
}

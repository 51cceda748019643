//! Why synthesis gave a fixed point no verified set, told the way `check`
//! tells a spec's errors: a code, the fixed point's entry in the spec (and
//! the sections at fault), the cause and a hint.

use std::fmt;

use mpcbf_dsl::display::num;
use mpcbf_dsl::{Code, Diagnostic, Diagnostics, Problem, Span};

use crate::certify::tube::{Crowding, Shares};
use crate::certify::verify::{self, Failure};

/// The cause of one failure.
#[derive(Debug, Clone, PartialEq)]
pub enum Cause {
    /// The point is not strictly inside a safe-set row (validation refuses
    /// this; kept for problems built by hand).
    NotInside {
        /// The row as written.
        constraint: String,
        /// Its value at the point.
        value: f64,
    },
    /// A safe-set row of degree 3 or 4 has no SOS certificate for any
    /// ball around the point.
    NoSosBall {
        /// The row as written.
        constraint: String,
    },
    /// The equilibrium input is outside its bounds (validation refuses
    /// this; kept for problems built by hand).
    InputOutsideBounds {
        /// The input.
        input: String,
    },
    /// An unstable mode that only inputs on their bounds could move: such
    /// an input gets no feedback.
    InputOnBound {
        /// The eigenvalue, formatted.
        mode: String,
        /// The inputs on a bound.
        inputs: Vec<String>,
    },
    /// An unstable mode that no input moves.
    Unstabilizable {
        /// The eigenvalue, formatted.
        mode: String,
    },
    /// The programs are infeasible (the solver proved it).
    Infeasible,
    /// The robust programs fail for this disturbance; `largest` is the
    /// largest scale of the box found to pass (bisection), if any did.
    DisturbanceTooLarge {
        /// The scale and the half-widths it gives.
        largest: Option<(f64, Vec<f64>)>,
        /// The half-widths of the spec's box.
        half_width: Vec<f64>,
        /// The search's time limit in seconds, when it stopped there
        /// before its last probe (`Options::search_limit`).
        stopped: Option<f64>,
    },
    /// The tube's last error box does not fit in the room around the point.
    TubeTooWide {
        /// `ē_N`.
        last_box: Vec<f64>,
        /// What it leaves no room for.
        crowded: Vec<Crowding>,
        /// Where `W` comes from, to name the lever for each part (boxed:
        /// `Cause` travels in every synthesis `Result`).
        shares: Box<Shares>,
    },
    /// The solver did not reach an answer that can be trusted.
    Solver {
        /// What it reported.
        status: String,
    },
    /// The solver's answer failed verification even after shrinking.
    Verification(Vec<Failure>),
    /// Something synthesis does not support.
    Unsupported(String),
}

impl Cause {
    /// The diagnostic code.
    pub fn code(&self) -> Code {
        match self {
            Cause::NotInside { .. } => Code::FixedPointUnsafe,
            Cause::InputOutsideBounds { .. } => Code::NotEquilibrium,
            Cause::NoSosBall { .. } | Cause::Infeasible => Code::NoInvariantSet,
            Cause::InputOnBound { .. } => Code::InputOnBound,
            Cause::Unstabilizable { .. } => Code::Unstabilizable,
            Cause::DisturbanceTooLarge { .. } => Code::DisturbanceTooLarge,
            Cause::TubeTooWide { .. } => Code::TubeTooWide,
            Cause::Solver { .. } => Code::SolverTrouble,
            Cause::Verification(_) => Code::NotVerified,
            Cause::Unsupported(_) => Code::Unsupported,
        }
    }

    /// What to do about it.
    pub fn hint(&self) -> String {
        match self {
            Cause::NotInside { .. } => "move the point strictly inside the safe set".into(),
            Cause::NoSosBall { .. } => {
                "a degree-4 row is certified on a ball around the point; move the point away from where the row pinches to zero".into()
            }
            Cause::InputOutsideBounds { .. } => "a fixed point needs an admissible equilibrium input".into(),
            Cause::InputOnBound { inputs, .. } => format!(
                "an input on its bound gets no feedback, since any would push it past the bound; \
                 widen the bound of {}, or move the point so that its equilibrium input is strictly inside",
                list(inputs)
            ),
            Cause::Unstabilizable { .. } => {
                "no invariant set exists around a point with an unstable mode the inputs cannot reach; check B (which input drives that mode) and the sign of A".into()
            }
            Cause::Infeasible => {
                "the inputs' room at the point bounds the feedback, and the set must fit the safe set; \
                 a badly scaled model (states or inputs of very different sizes, dt far from the fastest mode) \
                 is the usual cause, else widen the input bounds".into()
            }
            Cause::DisturbanceTooLarge { largest: Some(_), .. } => {
                "shrink the disturbance bounds toward the size that passes, or shorten the horizon (the tube grows with it)".into()
            }
            Cause::DisturbanceTooLarge { largest: None, .. } => {
                "even a much smaller box fails here: the point may be too close to the safe set's edge or the input bounds; \
                 move it inward, or shorten the horizon".into()
            }
            Cause::TubeTooWide { shares, .. } => tube_levers(shares),
            Cause::Solver { .. } => {
                "the problem may be ill-conditioned: a dt far too small or too large for the dynamics, \
                 or weights and bounds of very different scales".into()
            }
            Cause::Verification(_) => {
                "the solver's set was shrunk up to 40 times and still failed an exact check; please report this spec".into()
            }
            Cause::Unsupported(_) => "see docs/spec-language.md for what synthesis supports".into(),
        }
    }
}

impl fmt::Display for Cause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Cause::NotInside { constraint, value } => {
                write!(
                    f,
                    "it is not strictly inside `{constraint}` (g = {value:.3e})"
                )
            }
            Cause::NoSosBall { constraint } => {
                write!(
                    f,
                    "no SOS certificate of `{constraint}` exists for any ball around it"
                )
            }
            Cause::InputOutsideBounds { input } => {
                write!(f, "its equilibrium input {input} is outside its bounds")
            }
            Cause::InputOnBound { mode, inputs } => write!(
                f,
                "the mode with eigenvalue {mode} is unstable, and only {} could move it, which {} on {} bound here",
                list(inputs),
                if inputs.len() == 1 { "sits" } else { "sit" },
                if inputs.len() == 1 { "its" } else { "their" }
            ),
            Cause::Unstabilizable { mode } => {
                write!(
                    f,
                    "the mode with eigenvalue {mode} is unstable, and no input moves it"
                )
            }
            Cause::Infeasible => write!(
                f,
                "the invariant-set programs are infeasible: no ellipsoid with a linear law around it meets the input bounds and the safe set"
            ),
            Cause::DisturbanceTooLarge {
                largest,
                half_width,
                stopped,
            } => {
                write!(
                    f,
                    "no robust set was found for the disturbance box of half-widths {}",
                    vector(half_width)
                )?;
                match largest {
                    // The scale that passed, to three digits.
                    Some((scale, w)) => write!(
                        f,
                        "; the box scaled by {scale:.3} (half-widths {}) gives one",
                        vector(w)
                    )?,
                    None => write!(f, "; nor for the box scaled by 1/64")?,
                }
                match stopped {
                    Some(limit) => write!(
                        f,
                        " (the search stopped at its limit of {limit} s, so a larger box may pass; `--search-seconds` gives it longer)"
                    ),
                    None => Ok(()),
                }
            }
            Cause::TubeTooWide {
                last_box,
                crowded,
                shares,
            } => {
                write!(
                    f,
                    "the tube's last error box ē_N = {} does not fit around it: ",
                    vector(last_box)
                )?;
                let parts: Vec<String> = crowded.iter().map(crowding).collect();
                f.write_str(&parts.join("; "))?;
                write_shares(f, shares)
            }
            Cause::Solver { status } => {
                write!(
                    f,
                    "the SDP solver did not converge to a trusted solution ({status})"
                )
            }
            Cause::Verification(failures) => write!(
                f,
                "its set failed verification even after shrinking: {}",
                verify::list(failures)
                    .lines()
                    .map(str::trim)
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
            Cause::Unsupported(what) => f.write_str(what),
        }
    }
}

/// One failure: a fixed point (by name) or the whole spec, and the cause.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthFailure {
    /// The fixed point, or `None` for the whole spec.
    pub fixed_point: Option<String>,
    /// Why.
    pub cause: Cause,
}

impl fmt::Display for SynthFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.fixed_point {
            Some(p) => write!(f, "fixed point `{p}`: {}", self.cause),
            None => write!(f, "{}", self.cause),
        }
    }
}

/// Why synthesis failed: every named fixed point that got no set, in the
/// spec's order (an `auto` point is dropped with its reason instead).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", self.failures.iter().map(|f| f.to_string()).collect::<Vec<_>>().join("\n"))]
pub struct SynthError {
    /// The failures, at least one.
    pub failures: Vec<SynthFailure>,
}

impl SynthError {
    /// One failure.
    pub fn one(fixed_point: Option<String>, cause: Cause) -> Self {
        SynthError {
            failures: vec![SynthFailure { fixed_point, cause }],
        }
    }

    /// The codes, in order.
    pub fn codes(&self) -> Vec<Code> {
        self.failures.iter().map(|f| f.cause.code()).collect()
    }

    /// The failures as diagnostics against the spec, located at each
    /// fixed point's entry, or `None` if the problem has no source map
    /// (it was read from JSON).
    pub fn diagnostics(&self, problem: &Problem) -> Option<Diagnostics> {
        let map = &problem.source;
        if map.text.is_empty() {
            return None;
        }
        let errors = self
            .failures
            .iter()
            .map(|f| diagnostic(problem, f))
            .collect();
        Some(map.diagnostics(errors))
    }
}

/// `f` as a diagnostic at its fixed point's entry, with labels on the
/// sections its cause names.
pub(crate) fn diagnostic(problem: &Problem, f: &SynthFailure) -> Diagnostic {
    let map = &problem.source;
    let j = f
        .fixed_point
        .as_ref()
        .and_then(|name| problem.fixed_points.iter().position(|p| &p.name == name));
    let (span, label) = match j.and_then(|j| map.fixed_point(j)) {
        Some(span) => (span, "this fixed point".to_string()),
        None => (Span::default(), "in this spec".to_string()),
    };
    let message = match &f.fixed_point {
        Some(p) => format!("fixed point `{p}` can get no verified set: {}", f.cause),
        None => format!("synthesis failed: {}", f.cause),
    };
    let mut d = Diagnostic::new(f.cause.code(), message, span, label).hint(f.cause.hint());
    let extra: Vec<(Option<Span>, &str)> = match &f.cause {
        Cause::DisturbanceTooLarge { .. } => vec![(map.disturbance, "the disturbance")],
        Cause::TubeTooWide { shares, .. } => {
            let mut labels = vec![
                (map.disturbance, "the disturbance"),
                (map.horizon, "the horizon the tube spans"),
            ];
            if shares.gap_fraction() > 0.0 {
                labels.push((map.dt, "the sample time the gap grows with"));
            }
            labels
        }
        Cause::InputOnBound { .. } => vec![(map.input_constraints, "the input bounds")],
        _ => Vec::new(),
    };
    for (s, what) in extra {
        if let Some(s) = s {
            d = d.label(s, what);
        }
    }
    d
}

/// `; W = …`: the declared box and, with a sampling gap, its share, and
/// the widening between samples.
fn write_shares(f: &mut fmt::Formatter<'_>, s: &Shares) -> fmt::Result {
    let gap = s.gap_fraction();
    if gap == 0.0 {
        return write!(f, "; W = {} as declared", vector(&s.total));
    }
    if s.declared.iter().all(|v| *v == 0.0) {
        write!(
            f,
            "; W = {} is the sampling gap alone (no disturbance is declared)",
            vector(&s.total)
        )?;
    } else {
        write!(
            f,
            "; W = {} is the declared {} plus the sampling gap {} ({:.0} % of W)",
            vector(&s.total),
            vector(&s.declared),
            vector(&s.gap),
            100.0 * gap
        )?;
    }
    if s.segment.iter().any(|v| *v > 0.0) {
        write!(
            f,
            ", and the path between samples widens every stage's box by {}",
            vector(&s.segment)
        )?;
    }
    Ok(())
}

/// The hint of E1005: the lever for each part of the tube, the largest
/// part's first.
fn tube_levers(s: &Shares) -> String {
    let gap = s.gap_fraction();
    let mut levers = Vec::new();
    let dt = (gap > 0.0 || s.segment.iter().any(|v| *v > 0.0)).then(|| {
        format!(
            "a smaller dt shrinks the sampling gap ({:.0} % of W) and the widening between samples",
            100.0 * gap
        )
    });
    let declared = (s.declared.iter().any(|v| *v > 0.0)).then(|| {
        format!(
            "a smaller `disturbance` box shrinks the declared part ({:.0} % of W)",
            100.0 * (1.0 - gap)
        )
    });
    if gap >= 0.5 {
        levers.extend(dt.into_iter().chain(declared));
    } else {
        levers.extend(declared.into_iter().chain(dt));
    }
    levers.push("a shorter horizon shrinks ē_N, which adds up N stages of error".into());
    levers.push("moving the point away from the edges it crowds leaves it more room".into());
    levers.join("; ")
}

fn crowding(c: &Crowding) -> String {
    match c {
        Crowding::SafeSet {
            constraint,
            corner,
            value,
            needed,
        } if *needed == 0.0 => format!(
            "its corner {} is outside `{constraint}` (g = {})",
            vector(corner),
            num(*value)
        ),
        Crowding::SafeSet {
            constraint,
            corner,
            value,
            needed,
        } => format!(
            "at its corner {} `{constraint}` is {}, where a robust set needs more than 2κ_N = {}",
            vector(corner),
            num(*value),
            num(*needed)
        ),
        Crowding::Input {
            what,
            row,
            room,
            spent,
        } => format!(
            "{} `{what}` has room {} at the equilibrium, and the tube spends {} of it",
            if *row { "input row" } else { "input" },
            num(*room),
            num(*spent)
        ),
    }
}

fn vector(v: &[f64]) -> String {
    format!(
        "({})",
        v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")
    )
}

fn list(names: &[String]) -> String {
    names
        .iter()
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

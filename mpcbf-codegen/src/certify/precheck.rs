//! Pass `precheck`: the checks of a valid problem that need the tube but
//! no solver, run by [`crate::load`] so that `mpcbf-gen check` reports
//! them beside validation's errors.
//!
//! Assumes: a validated `Problem`. Guarantees: with a disturbance (or
//! `plant = continuous`), a tube that can be built, and every named fixed
//! point with room for the tube's last error box; otherwise located
//! diagnostics (E0301, E0801, E1005), never a panic.

use mpcbf_dsl::{Code, Diagnostic, Diagnostics, Problem};

use super::synth::{Cause, SynthFailure, diagnostic};

/// The checks that need the tube but no solver, run with validation
/// ([`crate::load`], so `mpcbf-gen check` reports them): the sample time
/// against the polynomial field's rate over the safe set's box
/// (`dt_rate.rs`, E0301), then every named fixed
/// point whose room the tube's last error box overflows
/// ([`super::tube::crowding`]). An `auto` point is left to synthesis,
/// which drops it with the same reason.
pub fn precheck(problem: &Problem) -> Result<(), Diagnostics> {
    if let Some(d) = super::dt_rate::check(problem) {
        return Err(problem.source.diagnostics(vec![d]));
    }
    let tube = match super::tube::Tube::of(problem) {
        Ok(Some(tube)) => tube,
        Ok(None) => return Ok(()),
        // A tube that cannot be built (no box around the safe set, no
        // enclosure of the sampled flow, no stabilizing gain) is reported
        // before any program is solved.
        Err(e) => {
            let map = &problem.source;
            let (span, label) = match (&e, map.safe_set, map.disturbance) {
                (super::tube::TubeError::Unbounded, Some(s), _)
                | (super::tube::TubeError::Sampling(_), Some(s), _) => (s, "this safe set"),
                (_, _, Some(d)) => (d, "the disturbance"),
                _ => (map.safe_set.unwrap_or_default(), "in this spec"),
            };
            let d = Diagnostic::new(
                Code::Unsupported,
                format!("the disturbance tube cannot be built: {e}"),
                span,
                label,
            )
            .hint("see docs/robust.md for what the tube needs");
            return Err(map.diagnostics(vec![d]));
        }
    };
    let errors: Vec<Diagnostic> = problem
        .fixed_points
        .iter()
        .enumerate()
        .filter(|(_, p)| !p.auto)
        .filter_map(|(j, p)| {
            let crowded = super::tube::crowding(problem, &tube, j);
            (!crowded.is_empty()).then(|| {
                let f = SynthFailure {
                    fixed_point: Some(p.name.clone()),
                    cause: Cause::TubeTooWide {
                        last_box: tube.state[tube.horizon()].clone(),
                        crowded,
                        shares: Box::new(tube.shares()),
                    },
                };
                diagnostic(problem, &f)
            })
        })
        .collect();
    if errors.is_empty() {
        Ok(())
    } else {
        Err(problem.source.diagnostics(errors))
    }
}

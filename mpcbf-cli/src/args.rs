//! Value parsers for the command line's numbers: every number is checked
//! where it is read, so a NaN state, a zero count or a horizon too large to
//! allocate ends as clap's usage error (exit 2), never as a run reported
//! safe, an empty result or a panic. The limits are documented in
//! docs/simulate.md.

/// The most control steps one run may take.
pub const MAX_STEPS: usize = 1_000_000;
/// The longest horizon of the `classic-long` baseline: its workspace grows
/// linearly in the horizon and its solves linearly too, so beyond this a run
/// is impractical rather than informative.
pub const MAX_LONG_HORIZON: usize = 2_000;
/// The most grid points per axis of the region-of-attraction map.
pub const MAX_GRID: usize = 201;
/// The most Monte Carlo runs.
pub const MAX_RUNS: usize = 1_000_000;

/// A finite number (states, references).
pub fn finite(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("`{s}` is not finite"))
    }
}

/// A finite number above zero (tolerances).
pub fn positive(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("`{s}` must be above 0"))
    }
}

/// A finite number of at least zero (disturbance bounds).
pub fn non_negative(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("`{s}` must be at least 0"))
    }
}

/// What `--disturbance` names: a bound `d` (uniform in `[−d, d]` on every
/// state), or `spec`, the box the spec's `disturbance` section declares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DisturbanceArg {
    /// `[−d, d]` on every state.
    Bound(f64),
    /// The spec's declared box.
    Spec,
}

/// `spec`, or a finite number of at least zero.
pub fn disturbance(s: &str) -> Result<DisturbanceArg, String> {
    if s.trim() == "spec" {
        Ok(DisturbanceArg::Spec)
    } else {
        non_negative(s)
            .map(DisturbanceArg::Bound)
            .map_err(|e| format!("{e}, or `spec` for the spec's declared box"))
    }
}

/// A count in `lo..=hi`.
fn count(s: &str, lo: usize, hi: usize) -> Result<usize, String> {
    let v: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a whole number from {lo} to {hi}"))?;
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!("`{s}` is outside {lo}..={hi}"))
    }
}

/// RK4 substeps per sample of the continuous plant.
pub fn substeps(s: &str) -> Result<usize, String> {
    count(s, 1, 10_000)
}

/// Control steps per run.
pub fn steps(s: &str) -> Result<usize, String> {
    count(s, 1, MAX_STEPS)
}

/// The long baseline's horizon.
pub fn long_horizon(s: &str) -> Result<usize, String> {
    count(s, 1, MAX_LONG_HORIZON)
}

/// Grid points per axis.
pub fn grid(s: &str) -> Result<usize, String> {
    count(s, 2, MAX_GRID)
}

/// Monte Carlo runs.
pub fn runs(s: &str) -> Result<usize, String> {
    count(s, 1, MAX_RUNS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_checked_where_they_are_read() {
        assert_eq!(finite("-0.25"), Ok(-0.25));
        for bad in ["NaN", "nan", "inf", "-inf", "1e400", "", "x"] {
            assert!(finite(bad).is_err(), "{bad}");
        }
        assert!(positive("0").is_err() && positive("1e-3").is_ok());
        assert!(non_negative("-1e-9").is_err() && non_negative("0").is_ok());
        assert!(steps("0").is_err() && steps("1").is_ok() && steps("-3").is_err());
        assert!(long_horizon("0").is_err() && long_horizon("2001").is_err());
        assert!(grid("1").is_err() && grid("2").is_ok() && grid("202").is_err());
        assert!(runs("0").is_err() && runs("99999999999999999999").is_err());
    }
}

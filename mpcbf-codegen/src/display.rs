//! Numbers formatted for people: the doc comments and README of generated
//! crates, the CLI's summaries and the simulation tables all print floats
//! the same way, so one value reads the same everywhere.

pub use mpcbf_dsl::display::num;

/// Formats a vector as `(a, b, c)`.
pub fn vec(v: &[f64]) -> String {
    format!(
        "({})",
        v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")
    )
}

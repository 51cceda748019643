//! Numbers formatted for people: the doc comments and README of generated
//! crates print floats as the CLI's summaries and the simulation tables do
//! (`mpcbf_dsl::display`), so one value reads the same everywhere.

pub use mpcbf_dsl::display::{num, vec};

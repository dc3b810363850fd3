//! What a run writes: the CSV time series ([`csv`]), `summary.json` ([`summary`]),
//! SVG plots like figures 5.3–5.25 ([`plot`]), and the Markdown table comparing
//! runs ([`table`]). All output is a pure function of the recording, so the same
//! scenario and seed give the same bytes.

pub mod csv;
pub mod num;
pub mod plot;
pub mod summary;
pub mod table;

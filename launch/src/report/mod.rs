//! What commands write and show, whatever they ran: the writer of a command's folder
//! ([`outputs::Outputs`]: text files, plots, `summary.json` last), a run's `summary.json`,
//! `blocks.csv` and success plot, the prediction accuracy, the statistics over seeds, the
//! plots themselves, and the progress bar.
//!
//! May use: the scenario, [`crate::files`]. Nothing here runs anything: the run, the
//! experiments and the inspectors use these writers, never the other way round.

pub mod accuracy;
pub mod blocks;
pub mod outputs;
pub mod plot;
pub mod progress;
pub mod stats;
pub mod summary;

//! The `memas` command's library: runs, experiments, benchmarks, output files and plots.
//! Only this crate spawns processes (DESIGN.md invariant 4).
#![forbid(unsafe_code)]

pub mod bench;
pub mod classic;
pub mod output;
pub mod plot;
pub mod progress;
pub mod stats;

/// A failure of a command, with its exit code (CONTRACT.md "Exit codes").
#[derive(Debug, thiserror::Error)]
pub enum Failure {
    /// Bad arguments or config: exit 2; the message names the key.
    #[error("{0}")]
    Config(String),
    /// Anything else: exit 1.
    #[error("{0}")]
    Io(String),
}

impl Failure {
    pub fn exit_code(&self) -> u8 {
        match self {
            Failure::Config(_) => 2,
            Failure::Io(_) => 1,
        }
    }
}

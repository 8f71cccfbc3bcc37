//! The `memas` command's library: runs, experiments, benchmarks, output files and plots.
//! Only this crate spawns processes (DESIGN.md invariant 4).
//!
//! The crate in folders by purpose, each layer using only those below it (checked by the test
//! `layout::no_circle_between_folders`):
//! - [`files`], [`signals`]: the base (atomic writes, Ctrl-C);
//! - [`scenario`] (and [`external`], its external agents): a run's configuration;
//! - [`report`]: what commands write and show (summaries, blocks, plots, statistics);
//! - [`run`]: a run, from its folder to its processes, on one host or several;
//! - [`experiments`]: the paper's experiments, the classic task, scaling, reproduce;
//!   [`inspect`]: a run seen from outside (ps, top, echo, hz, runs, replay, render);
//!   [`env`]: the minefield step by step, for the Python package;
//! - [`bench`]: the macro benchmarks.
#![forbid(unsafe_code)]

pub mod bench;
pub mod env;
pub mod experiments;
pub mod external;
pub mod files;
pub mod inspect;
pub mod report;
pub mod run;
pub mod scenario;
pub mod signals;

#[cfg(test)]
mod doc_links;
#[cfg(test)]
mod layout;

/// A failure of a command, with its exit code (CONTRACT.md "Exit codes").
#[derive(Debug, thiserror::Error)]
pub enum Failure {
    /// Bad arguments or config: exit 2; the message names the key.
    #[error("{0}")]
    Config(String),
    /// An agent process died and the policy was to stop: exit 3; the message names it.
    #[error("{0}")]
    AgentDied(String),
    /// Ctrl-C or SIGTERM: every process was stopped; exit 130.
    #[error("{0}")]
    Interrupted(String),
    /// A replay found a message that differs from the run's log: exit 4.
    #[error("{0}")]
    Mismatch(String),
    /// Anything else: exit 1.
    #[error("{0}")]
    Io(String),
}

impl Failure {
    pub fn exit_code(&self) -> u8 {
        match self {
            Failure::Config(_) => 2,
            Failure::AgentDied(_) => 3,
            Failure::Interrupted(_) => 130,
            Failure::Mismatch(_) => 4,
            Failure::Io(_) => 1,
        }
    }
}

//! The `memas` command's library: runs, experiments, benchmarks, output files and plots.
//! Only this crate spawns processes (DESIGN.md invariant 4).
#![forbid(unsafe_code)]

pub mod accuracy;
pub mod bench;
pub mod bench_ipc;
pub mod bench_opponents;
pub mod bench_world;
pub mod blocks;
pub mod claims;
pub mod classic;
pub mod env;
pub mod experiment;
pub mod experiment_report;
pub mod external;
pub mod hosts;
pub mod join;
pub mod live;
pub mod live_cmd;
pub mod models;
pub mod opponents;
pub mod output;
pub mod plan;
pub mod plot;
pub mod predators;
mod procs;
pub mod progress;
pub mod ps;
pub mod render;
pub mod replay;
pub mod reproduce;
pub mod reproduce_report;
pub mod run_files;
pub mod run_folder;
pub mod runs_cmd;
pub mod scaling;
pub mod scenario;
pub mod signals;
pub mod spawn;
pub mod stats;
pub mod summary;
pub mod tap;
pub mod top;
pub mod verdicts;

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

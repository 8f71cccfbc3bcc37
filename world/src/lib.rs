//! The minefield navigation task as pure, deterministic rules (spec/algorithms.md §3).
//!
//! Architecture invariant: the rules (everything but `process`) do no I/O, read no clock and
//! start no thread; a mission is a function of its config, the actions it is given and the RNG
//! passed in. `process` is the world's process loop: the only module that imports the bus.
#![forbid(unsafe_code)]

pub mod digest;
pub mod geom;
pub mod mission;
pub mod observed;
pub mod process;
pub mod rng;
pub mod scenario;
pub mod snapshot;

pub use geom::{Action, ActionSet, Cell, Heading, ACTIONS};
pub use mission::{
    ConfigError, Mission, NavigatorResult, Observation, Phase, RewardMode, RuleError, TaskConfig,
    Transition,
};
pub use snapshot::{Body, Field, Outcome, PhaseView, Role, Snapshot, SonarKind, StateLayout};

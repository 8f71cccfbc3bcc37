//! The minefield navigation task as pure, deterministic rules (spec/algorithms.md §3).
//!
//! Architecture invariant: nothing here does I/O, reads a clock or starts a thread. A mission
//! is a function of its config, the actions it is given and the RNG passed in.
#![forbid(unsafe_code)]

pub mod digest;
pub mod geom;
pub mod mission;
pub mod rng;
pub mod snapshot;

pub use geom::{Action, ActionSet, Cell, Heading, ACTIONS};
pub use mission::{
    ConfigError, Mission, NavigatorResult, Observation, Phase, RewardMode, RuleError, TaskConfig,
    Transition,
};
pub use snapshot::{Body, Field, Outcome, Role, Snapshot, SonarKind, StateLayout};

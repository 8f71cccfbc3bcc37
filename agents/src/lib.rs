//! The agents of MeMAS-P: learners (FALCON, BP-Q), TD learning, predators, behaviour
//! prediction with candidate opponent models, memetic operators and the agent state machine.
//!
//! Architecture invariant: only `process` (the process loop) and `store` (checkpoint and
//! opponent-data files) import the bus or do I/O; the learners see state vectors and actions,
//! the state machines see the world crate's observations and snapshots.
#![forbid(unsafe_code)]

#[doc(hidden)]
pub mod bench_support;
pub mod candidates;
pub mod external;
pub mod falcon;
pub mod learner;
pub mod machine;
pub mod memetic;
pub mod mlp;
pub mod model;
pub mod online;
pub mod predator;
pub mod prediction;
pub mod process;
pub mod queries;
pub mod scenario;
pub mod store;
pub mod td;

#[cfg(test)]
mod fixtures;

pub use falcon::{Falcon, FalconParams, LearnOutcome};
pub use learner::{Learner, LearnerKind, QLearner};
pub use mlp::{BpQ, MlpParams};
pub use td::{bounded_q, EpsSchedule, TdAgent, TdParams};

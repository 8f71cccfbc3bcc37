//! The agents of MeMAS-P: learners (FALCON, BP-Q), TD learning, and — in later issues —
//! behaviour prediction, memetic operators and the agent state machine.
//!
//! Architecture invariant: nothing here imports the bus or does I/O; the learners see
//! state vectors and actions, the state machine sees the world crate's observations.
#![forbid(unsafe_code)]

#[doc(hidden)]
pub mod bench_support;
pub mod falcon;
pub mod learner;
pub mod machine;
pub mod memetic;
pub mod mlp;
pub mod process;
pub mod scenario;
pub mod td;

pub use falcon::{Falcon, FalconParams, LearnOutcome};
pub use learner::{Learner, LearnerKind, QLearner};
pub use mlp::{BpQ, MlpParams};
pub use td::{bounded_q, EpsSchedule, TdAgent, TdParams};

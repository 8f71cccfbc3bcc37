//! Test inputs shared by the state machines' unit tests.

use memas_world::{ActionSet, Observation, Transition};

/// An adapted-task observation (30 sonar entries at 0.5, the target to the right) of agent
/// `agent` with the given activity, valid actions, reward and transition.
pub(crate) fn obs(
    agent: usize,
    active: bool,
    valid: ActionSet,
    reward: f64,
    transition: Transition,
) -> Observation {
    let mut state = vec![0.5; 30];
    state.extend([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]); // target to the right
    Observation {
        agent,
        step: 0,
        active,
        reward,
        transition,
        outcome: None,
        state,
        valid,
    }
}

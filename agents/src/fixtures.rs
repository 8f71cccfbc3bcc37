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

/// The `k`-th of a family of distinct classic-layout states (18 entries): one sonar reading
/// of 1/(1 + k) and bearing k mod 8; the online model's tests learn and ask these.
pub(crate) fn classic_state(k: usize) -> Vec<f64> {
    let mut s = vec![0.0; 18];
    s[k % 5] = 1.0 / (1 + k) as f64;
    s[10 + k % 8] = 1.0;
    s
}

//! The learner trait: anything that reads out Q(s, ·) for the five actions and learns a
//! target Q for one (s, a). FALCON and BP-Q implement it; TD learning is written once
//! against it (spec §2).

use memas_world::{Action, ACTIONS};
use serde::{Deserialize, Serialize};

use crate::falcon::Falcon;
use crate::mlp::BpQ;

/// A Q-value function approximator.
pub trait QLearner {
    /// Q(s, a) for all five actions (invalid ones included).
    fn q_values(&self, state: &[f64], out: &mut [f64; ACTIONS]);
    /// [`QLearner::q_values`], free to keep what it computed for the next calls (FALCON's
    /// memo of recent states); the same values bit for bit. The TD step reads through it.
    fn q_values_mut(&mut self, state: &[f64], out: &mut [f64; ACTIONS]) {
        self.q_values(state, out)
    }
    /// Move Q(s, a) towards `target`.
    fn learn(&mut self, state: &[f64], action: Action, target: f64);
    /// The learner's size: committed F2 nodes for FALCON, hidden units for BP-Q.
    fn codes(&self) -> usize;
}

/// Which learner a navigator uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LearnerKind {
    Falcon,
    Mlp,
}

impl LearnerKind {
    pub fn name(self) -> &'static str {
        match self {
            LearnerKind::Falcon => "falcon",
            LearnerKind::Mlp => "mlp",
        }
    }

    pub fn parse(s: &str) -> Option<LearnerKind> {
        match s {
            "falcon" | "td-falcon" => Some(LearnerKind::Falcon),
            "mlp" | "bp" | "bp-q" => Some(LearnerKind::Mlp),
            _ => None,
        }
    }
}

/// A learner of either kind, dispatched statically.
// one learner per agent, never held in bulk: the size of FALCON's search buffers in place
// costs nothing, a box would cost an indirection on every step
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Learner {
    Falcon(Falcon),
    Mlp(BpQ),
}

impl Learner {
    pub fn kind(&self) -> LearnerKind {
        match self {
            Learner::Falcon(_) => LearnerKind::Falcon,
            Learner::Mlp(_) => LearnerKind::Mlp,
        }
    }
}

impl QLearner for Learner {
    fn q_values(&self, state: &[f64], out: &mut [f64; ACTIONS]) {
        match self {
            Learner::Falcon(f) => f.q_values(state, out),
            Learner::Mlp(m) => m.q_values(state, out),
        }
    }

    fn q_values_mut(&mut self, state: &[f64], out: &mut [f64; ACTIONS]) {
        match self {
            Learner::Falcon(f) => f.q_values_memo(state, out),
            Learner::Mlp(m) => m.q_values(state, out),
        }
    }

    fn learn(&mut self, state: &[f64], action: Action, target: f64) {
        match self {
            Learner::Falcon(f) => {
                f.learn(state, action, target);
            }
            Learner::Mlp(m) => m.learn(state, action, target),
        }
    }

    fn codes(&self) -> usize {
        match self {
            Learner::Falcon(f) => f.committed(),
            Learner::Mlp(m) => m.hidden(),
        }
    }
}

impl QLearner for Falcon {
    fn q_values(&self, state: &[f64], out: &mut [f64; ACTIONS]) {
        Falcon::q_values(self, state, out)
    }
    fn q_values_mut(&mut self, state: &[f64], out: &mut [f64; ACTIONS]) {
        self.q_values_memo(state, out)
    }
    fn learn(&mut self, state: &[f64], action: Action, target: f64) {
        Falcon::learn(self, state, action, target);
    }
    fn codes(&self) -> usize {
        self.committed()
    }
}

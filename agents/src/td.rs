//! TD learning with bounded Q-learning and ε-greedy action choice (spec/algorithms.md §2),
//! written once for any [`QLearner`], with the four fixes to the 2008 quirks: r = 1 when the
//! flag is reached on the last step (the world gives it), maxQ = 0 for every terminal failure,
//! one ε per agent decayed once per mission, outcomes classified success first (the world).

use memas_world::{Action, ActionSet, Observation, Transition, ACTIONS};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::learner::QLearner;
use memas_world::rng::StreamRng;

/// A linearly decaying exploration rate: `initial`, minus `decay` per step of the schedule,
/// never below `min`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpsSchedule {
    pub initial: f64,
    pub decay: f64,
    pub min: f64,
}

impl EpsSchedule {
    /// TD-FALCON's action exploration: 0.5, −0.0005 per mission, floor 0.005 (spec §2).
    pub const TD_FALCON: EpsSchedule = EpsSchedule {
        initial: 0.5,
        decay: 0.0005,
        min: 0.005,
    };
    /// BP-Q's action exploration: 0.5, −0.00001 per mission, floor 0.005 (spec §2.1).
    pub const BP_Q: EpsSchedule = EpsSchedule {
        initial: 0.5,
        decay: 0.00001,
        min: 0.005,
    };

    /// Model exploration of behaviour prediction: 1.0, −0.0005 per prediction, floor 0
    /// (spec §9 #4).
    pub const EPS_MODEL: EpsSchedule = EpsSchedule {
        initial: 1.0,
        decay: 0.0005,
        min: 0.0,
    };

    /// The next value after `eps`.
    pub fn next(&self, eps: f64) -> f64 {
        if eps > self.min {
            (eps - self.decay).max(self.min)
        } else {
            eps
        }
    }
}

/// How the target Q of a transition is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum QRule {
    /// Qnew = Q + α·TD·(1 − Q) (TD-FALCON's bounded rule, the default).
    #[default]
    Bounded,
    /// Qnew = clamp(Q + α·TD, 0, 1).
    Unbounded,
    /// Qnew = r, no TD at all (the 2008 code's immediate-reward mode).
    Immediate,
}

/// TD parameters (Table 1 of the seed by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TdParams {
    /// TD learning rate α.
    pub td_rate: f64,
    /// Discount γ of the TD error.
    pub discount: f64,
    pub rule: QRule,
    /// Action exploration ε (`eps_action`), per mission.
    pub eps_action: EpsSchedule,
}

impl Default for TdParams {
    fn default() -> Self {
        TdParams {
            td_rate: 0.5,
            discount: 0.1,
            rule: QRule::Bounded,
            eps_action: EpsSchedule::TD_FALCON,
        }
    }
}

/// The bounded Q rule (spec §2): TD = r + γ·maxQ′ − Q; Qnew = Q + α·TD·(1 − Q).
pub fn bounded_q(q: f64, reward: f64, max_next: f64, td_rate: f64, discount: f64) -> f64 {
    let td = reward + discount * max_next - q;
    (q + td_rate * td * (1.0 - q)).clamp(0.0, 1.0)
}

/// The target Q for a transition under `p`.
pub fn q_target(p: &TdParams, q: f64, reward: f64, max_next: f64) -> f64 {
    match p.rule {
        QRule::Bounded => bounded_q(q, reward, max_next, p.td_rate, p.discount),
        QRule::Unbounded => (q + p.td_rate * (reward + p.discount * max_next - q)).clamp(0.0, 1.0),
        QRule::Immediate => reward.clamp(0.0, 1.0),
    }
}

/// The largest entry.
pub fn max_q(q: &[f64; ACTIONS]) -> f64 {
    q.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// The greedy action over `valid`, ties to the lowest index: the deterministic choice a
/// teacher demonstrates and a frozen predator plays.
pub fn greedy(q: &[f64; ACTIONS], valid: ActionSet) -> Option<Action> {
    let mut best: Option<Action> = None;
    for a in valid.iter() {
        if best.is_none_or(|b| q[a.index()] > q[b.index()]) {
            best = Some(a);
        }
    }
    best
}

/// ε-greedy over `valid` (spec §2 step 3): with probability ε uniform over `valid`, otherwise
/// the argmax with uniform random choice among ties.
pub fn eps_greedy(
    q: &[f64; ACTIONS],
    valid: ActionSet,
    eps: f64,
    rng: &mut impl Rng,
) -> Option<Action> {
    if valid.is_empty() {
        return None;
    }
    if rng.random::<f64>() < eps {
        return valid.nth(rng.random_range(0..valid.len()));
    }
    let best = q[greedy(q, valid)?.index()];
    let ties: ActionSet = valid.iter().filter(|a| q[a.index()] == best).collect();
    if ties.len() == 1 {
        ties.nth(0)
    } else {
        ties.nth(rng.random_range(0..ties.len()))
    }
}

/// The transition waiting for its next observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Pending {
    state: Vec<f64>,
    action: Action,
}

/// A TD learner acting in the world: learns each transition when the next observation
/// arrives (the lockstep protocol delivers s′ with the next observation), then acts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TdAgent<L> {
    pub learner: L,
    pub params: TdParams,
    eps: f64,
    rng: StreamRng,
    pending: Option<Pending>,
    /// Greedy and learning nothing ([`TdAgent::freeze`]); not kept in a checkpoint.
    #[serde(skip)]
    frozen: bool,
}

impl<L: QLearner> TdAgent<L> {
    /// `rng` is the agent's own named policy stream.
    pub fn new(learner: L, params: TdParams, rng: StreamRng) -> Self {
        TdAgent {
            learner,
            eps: params.eps_action.initial,
            params,
            rng,
            pending: None,
            frozen: false,
        }
    }

    /// Whether [`TdAgent::freeze`] froze it.
    pub fn is_frozen(&self) -> bool {
        self.frozen
    }

    /// From now on greedy (ε = 0) and learning nothing: `memas evaluate`'s
    /// navigators, as they were at a checkpoint.
    pub fn freeze(&mut self) {
        self.frozen = true;
        self.eps = 0.0;
        self.pending = None;
    }

    /// The current action exploration rate.
    pub fn eps_action(&self) -> f64 {
        self.eps
    }

    /// Learn the pending transition from `obs` (spec §2 steps 5–6): Qsa is read now, maxQ′ is
    /// 1 after a terminal success, 0 after a terminal failure, otherwise the max over all five
    /// actions of Q(s′, ·).
    /// Returns the tuple (s, a, Qnew) it presented to the learner, if any.
    pub fn learn_from(&mut self, obs: &Observation) -> Option<(Vec<f64>, Action, f64)> {
        let p = self.pending.take()?;
        if self.frozen {
            return None;
        }
        let mut q = [0.0; ACTIONS];
        self.learner.q_values_mut(&p.state, &mut q);
        let q_sa = q[p.action.index()];
        let max_next = match obs.transition {
            Transition::Success => 1.0,
            Transition::Failure => 0.0,
            Transition::Continue => {
                self.learner.q_values_mut(&obs.state, &mut q);
                max_q(&q)
            }
        };
        let target = q_target(&self.params, q_sa, obs.reward, max_next);
        self.learner.learn(&p.state, p.action, target);
        Some((p.state, p.action, target))
    }

    /// The agent's own ε-greedy choice for `state` over `valid` (self learning).
    pub fn choose(&mut self, state: &[f64], valid: ActionSet) -> Option<Action> {
        let mut q = [0.0; ACTIONS];
        self.learner.q_values_mut(state, &mut q);
        eps_greedy(&q, valid, self.eps, &mut self.rng)
    }

    /// Its greedy choice (no exploration, ties to the lowest index).
    pub fn choose_greedy(&self, state: &[f64], valid: ActionSet) -> Option<Action> {
        let mut q = [0.0; ACTIONS];
        self.learner.q_values(state, &mut q);
        greedy(&q, valid)
    }

    /// Remember that `action` was executed in `state`; it is learned at the next observation.
    pub fn executed(&mut self, state: Vec<f64>, action: Action) {
        self.pending = Some(Pending { state, action });
    }

    /// The whole per-observation step of a self-learning agent: learn the previous transition,
    /// then (if still active) choose ε-greedily and remember the choice.
    pub fn step(&mut self, obs: &Observation) -> Option<Action> {
        self.learn_from(obs);
        if !obs.active {
            self.pending = None;
            return None;
        }
        let a = self.choose(&obs.state, obs.valid)?;
        self.executed(obs.state.clone(), a);
        Some(a)
    }

    /// Close a mission: drop any pending transition, decay ε once (spec §2, fix 3).
    pub fn end_mission(&mut self) {
        self.pending = None;
        // (a frozen agent's ε is 0, below every schedule's floor: it stays 0)
        self.eps = self.params.eps_action.next(self.eps);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn bounded_rule_vectors_of_spec_11() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(bounded_q(0.5, 1.0, 1.0, 0.5, 0.1), 0.65));
        assert!(close(bounded_q(0.5, 1.0, 1.0, 0.5, 0.9), 0.85));
        assert!(close(bounded_q(0.5, 0.0, 0.0, 0.5, 0.9), 0.375));
        assert!(close(bounded_q(0.5, 0.0, 0.8, 0.5, 0.9), 0.555));
    }

    #[test]
    fn eps_decays_linearly_to_its_floor() {
        let s = EpsSchedule::TD_FALCON;
        let mut e = s.initial;
        for _ in 0..1000 {
            e = s.next(e);
        }
        assert!((e - 0.005).abs() < 1e-12);
        assert_eq!(s.next(0.005), 0.005);
        let mut e = 0.5;
        for _ in 0..10 {
            e = s.next(e);
        }
        assert!((e - 0.495).abs() < 1e-12);
    }

    #[test]
    fn greedy_ties_go_to_the_lowest_valid_index() {
        let q = [0.2, 0.7, 0.7, 0.1, 0.7];
        assert_eq!(greedy(&q, ActionSet::ALL), Action::new(1));
        assert_eq!(greedy(&q, ActionSet::from_bits(0b10100)), Action::new(2));
        assert_eq!(greedy(&q, ActionSet::EMPTY), None);
    }

    #[test]
    fn eps_greedy_breaks_ties_uniformly_and_stays_in_the_valid_set() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let q = [0.9, 0.9, 0.1, 0.9, 0.2];
        let valid = ActionSet::from_bits(0b01011); // 0, 1, 3
        let mut counts = [0usize; 5];
        for _ in 0..3000 {
            counts[eps_greedy(&q, valid, 0.0, &mut rng).unwrap().index()] += 1;
        }
        assert_eq!(counts[2] + counts[4], 0);
        for &k in &[0, 1, 3] {
            assert!((850..=1150).contains(&counts[k]), "{counts:?}");
        }
        // full exploration covers every valid action and nothing else
        let mut seen = ActionSet::EMPTY;
        for _ in 0..200 {
            seen.insert(eps_greedy(&q, ActionSet::from_bits(0b00110), 1.0, &mut rng).unwrap());
        }
        assert_eq!(seen, ActionSet::from_bits(0b00110));
    }
}

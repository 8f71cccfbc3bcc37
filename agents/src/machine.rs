//! The agents' state machines (pure): fed the world's observations and teachers' answers,
//! they decide, learn and keep their counters. They know nothing of transports; the process
//! loop (`process`) carries their messages.

use std::collections::VecDeque;

use memas_world::rng::{stream, StreamRng};
use memas_world::{Action, ActionSet, Observation, Outcome, StateLayout, ACTIONS};

use crate::falcon::Falcon;
use crate::learner::{Learner, LearnerKind, QLearner};
use crate::memetic::{fitness, meme_selection, meme_variation};
use crate::mlp::BpQ;
use crate::scenario::{NavigatorSpec, PredatorPolicy, Social};
use crate::td::{greedy, TdAgent};

/// What a navigator does with an observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Execute this action.
    Act(Action),
    /// Ask this teacher for a demonstration first (then [`Navigator::on_demo`]).
    Ask { teacher: usize },
    /// Its mission is over (the last observation was learned).
    Finished,
}

/// Counters reported at each mission end.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    pub demos_requested: u64,
    pub demos_received: u64,
    pub demos_served: u64,
}

/// A navigator: TD learning with its own learner, plus MeMAS's memetic operators.
pub struct Navigator {
    pub index: usize,
    pub td: TdAgent<Learner>,
    spec: NavigatorSpec,
    variation_rng: StreamRng,
    history: VecDeque<bool>,
    fitness_table: Vec<f64>,
    asked: Option<(Vec<f64>, ActionSet)>,
    pub counters: Counters,
}

impl Navigator {
    /// Navigator `index` of a run with root seed `seed`; streams `policy`, `init-weights`
    /// and `variation` are its own.
    pub fn new(index: usize, seed: u64, layout: &StateLayout, spec: NavigatorSpec) -> Navigator {
        let learner = match spec.learner {
            LearnerKind::Falcon => Learner::Falcon(Falcon::new(layout.len(), spec.falcon.clone())),
            LearnerKind::Mlp => Learner::Mlp(BpQ::new(
                layout.clone(),
                spec.mlp.clone(),
                &mut stream(seed, "navigator", index as u64, "init-weights"),
            )),
        };
        Navigator {
            index,
            td: TdAgent::new(
                learner,
                spec.td,
                stream(seed, "navigator", index as u64, "policy"),
            ),
            variation_rng: stream(seed, "navigator", index as u64, "variation"),
            spec,
            history: VecDeque::new(),
            fitness_table: Vec::new(),
            asked: None,
            counters: Counters::default(),
        }
    }

    /// Success rate over the fitness window.
    pub fn fitness(&self) -> f64 {
        fitness(self.history.iter().copied())
    }

    /// Learn from `obs`, then decide (spec §2 and Alg. 1). `mission_fitness` is every
    /// navigator's fitness fixed for this mission; it comes with the first observation.
    pub fn observe(&mut self, obs: &Observation, mission_fitness: &[f64]) -> Decision {
        if !mission_fitness.is_empty() {
            self.fitness_table = mission_fitness.to_vec();
        }
        self.td.learn_from(obs);
        if !obs.active {
            self.history
                .push_back(obs.outcome == Some(Outcome::Success));
            while self.history.len() > self.spec.fitness_window.max(1) {
                self.history.pop_front();
            }
            self.td.end_mission();
            self.asked = None;
            return Decision::Finished;
        }
        if self.spec.social == Social::Memas {
            if let Some(t) = meme_selection(&self.fitness_table, self.index) {
                self.asked = Some((obs.state.clone(), obs.valid));
                self.counters.demos_requested += 1;
                return Decision::Ask { teacher: t };
            }
        }
        let a = self
            .td
            .choose(&obs.state, obs.valid)
            .expect("an active agent has a valid action");
        self.td.executed(obs.state.clone(), a);
        Decision::Act(a)
    }

    /// The teacher's answer arrived (meme transmission): vary it, execute it, and learn it at
    /// the next observation. An answer outside the valid set falls back to self learning.
    pub fn on_demo(&mut self, demo: Action) -> Option<Action> {
        let (state, valid) = self.asked.take()?;
        let a = if valid.contains(demo) {
            self.counters.demos_received += 1;
            meme_variation(
                demo,
                valid,
                self.spec.variation_prob,
                &mut self.variation_rng,
            )
        } else {
            self.td.choose(&state, valid)?
        };
        self.td.executed(state, a);
        Some(a)
    }

    /// Meme expression: this agent's greedy action for a student's state over the student's
    /// valid actions (spec §4; no exploration, no random state).
    pub fn demonstrate(&mut self, state: &[f64], valid: ActionSet) -> Option<Action> {
        let mut q = [0.0; ACTIONS];
        self.td.learner.q_values(state, &mut q);
        let a = greedy(&q, valid);
        if a.is_some() {
            self.counters.demos_served += 1;
        }
        a
    }

    pub fn codes(&self) -> usize {
        self.td.learner.codes()
    }
}

/// A predator with a fixed policy.
pub struct Predator {
    pub policy: PredatorPolicy,
}

impl Predator {
    /// The chase policy: the action whose new heading points closest to the relative bearing
    /// of the nearest active navigator (the bearing one-hot at the end of the state), among the
    /// valid ones; ties to the lowest index.
    pub fn act(&self, obs: &Observation) -> Option<Action> {
        match self.policy {
            PredatorPolicy::Chase => {
                let b = obs.state.len().checked_sub(8)?;
                let bearing = obs.state[b..].iter().position(|v| *v == 1.0)? as i32;
                // relative bearing 0..8 → signed eighths in −3..=4; action a turns by a − 2
                let want = if bearing > 4 { bearing - 8 } else { bearing };
                obs.valid
                    .iter()
                    .min_by_key(|a| ((a.index() as i32 - 2) - want).abs())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use memas_world::{StateLayout, Transition};

    fn obs(active: bool, valid: ActionSet) -> Observation {
        let mut state = vec![0.5; 30];
        state.extend([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]); // target to the right
        Observation {
            agent: 0,
            step: 0,
            active,
            reward: 0.0,
            transition: Transition::Continue,
            outcome: None,
            state,
            valid,
        }
    }

    #[test]
    fn chase_turns_towards_the_bearing() {
        let p = Predator {
            policy: PredatorPolicy::Chase,
        };
        assert_eq!(p.act(&obs(true, ActionSet::ALL)), Some(Action::RIGHT));
        assert_eq!(
            p.act(&obs(true, ActionSet::from_bits(0b00111))),
            Some(Action::FRONT)
        );
    }

    #[test]
    fn the_fittest_navigator_learns_alone_and_a_weaker_one_asks() {
        let spec = NavigatorSpec::default();
        let mut n0 = Navigator::new(0, 1, &StateLayout::adapted(), spec.clone());
        assert!(matches!(
            n0.observe(&obs(true, ActionSet::ALL), &[0.5, 0.2, 0.1]),
            Decision::Act(_)
        ));
        let mut n2 = Navigator::new(2, 1, &StateLayout::adapted(), spec);
        assert_eq!(
            n2.observe(&obs(true, ActionSet::ALL), &[0.5, 0.2, 0.1]),
            Decision::Ask { teacher: 0 }
        );
        let a = n2.on_demo(Action::LEFT).unwrap();
        assert!(ActionSet::ALL.contains(a));
        assert_eq!(n2.counters.demos_received, 1);
    }

    #[test]
    fn a_teachers_answer_is_the_same_before_or_after_its_own_action() {
        // Two identical teachers with a pending transition. After learning from its step-t
        // observation, one answers before choosing its own action, the other after: the same
        // answer, because expression is greedy and uses no random state.
        let spec = NavigatorSpec::default();
        let mut a = Navigator::new(0, 3, &StateLayout::adapted(), spec.clone());
        let mut b = Navigator::new(0, 3, &StateLayout::adapted(), spec);
        let o0 = obs(true, ActionSet::ALL);
        a.observe(&o0, &[0.9, 0.0]);
        b.observe(&o0, &[0.9, 0.0]);
        let mut o1 = obs(true, ActionSet::ALL);
        o1.state[0] = 1.0;
        o1.state[5] = 0.0;
        let mut req = obs(true, ActionSet::from_bits(0b10110));
        req.state[1] = 0.2;
        a.td.learn_from(&o1);
        let before = a.demonstrate(&req.state, req.valid);
        let _own = a.td.choose(&o1.state, o1.valid);
        b.observe(&o1, &[]);
        let after = b.demonstrate(&req.state, req.valid);
        assert_eq!(before, after);
        assert!(before.is_some_and(|x| req.valid.contains(x)));
    }
}

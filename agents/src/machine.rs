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
    pub tuples_merged: u64,
}

/// What a navigator knows of every navigator when a mission starts: their last reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Peer {
    pub fitness: f64,
    pub aq: f64,
    pub bq: f64,
}

/// Advice Exchange bookkeeping (spec §6).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AeState {
    epoch_successes: u64,
    epoch_missions: u64,
    /// Current, average and best quality.
    pub cq: f64,
    pub aq: f64,
    pub bq: f64,
    pub advisor: Option<usize>,
}

/// The AE acceptance rule (spec §6): advisor j = argmax_{k≠i} aq_k (ties to the lowest index),
/// accepted only if cq_i < (1 − δ)·aq_j and bq_i < bq_j.
pub fn ae_advisor(me: usize, mine: &AeState, peers: &[Peer], delta: f64) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (k, p) in peers.iter().enumerate() {
        if k != me && best.is_none_or(|b| p.aq > peers[b].aq) {
            best = Some(k);
        }
    }
    best.filter(|&j| mine.cq < (1.0 - delta) * peers[j].aq && mine.bq < peers[j].bq)
}

/// A learning tuple (s, a, Qnew).
pub type Tuple = (Vec<f64>, Action, f64);

/// A navigator: TD learning with its own learner, plus the social learning of its mode
/// (MeMAS's memetic operators, Advice Exchange, or Parallel Transfer Learning).
pub struct Navigator {
    pub index: usize,
    pub td: TdAgent<Learner>,
    spec: NavigatorSpec,
    variation_rng: StreamRng,
    history: VecDeque<bool>,
    fitness_table: Vec<f64>,
    asked: Option<(Vec<f64>, ActionSet)>,
    pub ae: AeState,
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
            ae: AeState::default(),
            counters: Counters::default(),
        }
    }

    pub fn social(&self) -> Social {
        self.spec.social
    }

    /// Success rate over the fitness window.
    pub fn fitness(&self) -> f64 {
        fitness(self.history.iter().copied())
    }

    /// This navigator's entry in every navigator's peer table.
    pub fn as_peer(&self) -> Peer {
        Peer {
            fitness: self.fitness(),
            aq: self.ae.aq,
            bq: self.ae.bq,
        }
    }

    /// A mission starts: fix the fitness table for it (spec §4), and at an epoch boundary
    /// re-evaluate the AE advisor (spec §6). `peers[i]` is navigator i's last report.
    pub fn begin_mission(&mut self, mission: u64, peers: &[Peer]) {
        self.fitness_table = peers.iter().map(|p| p.fitness).collect();
        let own = self.fitness();
        if let Some(me) = self.fitness_table.get_mut(self.index) {
            *me = own;
        }
        let e = self.spec.ae.epoch.max(1);
        if self.spec.social == Social::Ae && mission > 0 && mission % e == 0 {
            self.ae.advisor = ae_advisor(self.index, &self.ae, peers, self.spec.ae.delta);
        }
    }

    fn end_mission(&mut self, success: bool) {
        self.history.push_back(success);
        while self.history.len() > self.spec.fitness_window.max(1) {
            self.history.pop_front();
        }
        let ae = &mut self.ae;
        ae.epoch_missions += 1;
        ae.epoch_successes += success as u64;
        if ae.epoch_missions >= self.spec.ae.epoch.max(1) {
            ae.cq = ae.epoch_successes as f64 / ae.epoch_missions as f64;
            ae.aq = self.spec.ae.eta * ae.aq + (1.0 - self.spec.ae.eta) * ae.cq;
            ae.bq = ae.cq.max(self.spec.ae.best_decay * ae.bq);
            ae.epoch_missions = 0;
            ae.epoch_successes = 0;
        }
        self.td.end_mission();
        self.asked = None;
    }

    /// Learn from `obs`, then decide (spec §2, Alg. 1; §6 for AE). Returns the decision and the
    /// tuple just learned (PTL broadcasts it).
    pub fn observe(&mut self, obs: &Observation) -> (Decision, Option<Tuple>) {
        let learned = self.td.learn_from(obs);
        if !obs.active {
            self.end_mission(obs.outcome == Some(Outcome::Success));
            return (Decision::Finished, learned);
        }
        let teacher = match self.spec.social {
            Social::Memas => meme_selection(&self.fitness_table, self.index),
            Social::Ae => self.ae.advisor,
            Social::None | Social::Ptl => None,
        };
        if let Some(t) = teacher {
            self.asked = Some((obs.state.clone(), obs.valid));
            self.counters.demos_requested += 1;
            return (Decision::Ask { teacher: t }, learned);
        }
        let a = self
            .td
            .choose(&obs.state, obs.valid)
            .expect("an active agent has a valid action");
        self.td.executed(obs.state.clone(), a);
        (Decision::Act(a), learned)
    }

    /// The teacher's answer arrived (meme transmission): vary it (MeMAS only), execute it, and
    /// learn it at the next observation. An answer outside the valid set falls back to self
    /// learning.
    pub fn on_demo(&mut self, demo: Action) -> Option<Action> {
        let (state, valid) = self.asked.take()?;
        let a = if valid.contains(demo) {
            self.counters.demos_received += 1;
            if self.spec.social == Social::Memas {
                meme_variation(
                    demo,
                    valid,
                    self.spec.variation_prob,
                    &mut self.variation_rng,
                )
            } else {
                demo
            }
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

    /// PTL (spec §7): present another agent's learning tuple to this agent's learner with the
    /// ordinary learning rule; nothing is executed.
    pub fn merge(&mut self, state: &[f64], action: Action, q: f64) {
        self.td.learner.learn(state, action, q);
        self.counters.tuples_merged += 1;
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
        let peers = |f: [f64; 3]| {
            f.map(|fitness| Peer {
                fitness,
                ..Peer::default()
            })
        };
        let mut n0 = Navigator::new(0, 1, &StateLayout::adapted(), spec.clone());
        n0.history.push_back(true);
        n0.begin_mission(1, &peers([0.5, 0.2, 0.1]));
        assert!(matches!(
            n0.observe(&obs(true, ActionSet::ALL)).0,
            Decision::Act(_)
        ));
        let mut n2 = Navigator::new(2, 1, &StateLayout::adapted(), spec);
        n2.begin_mission(1, &peers([0.5, 0.2, 0.1]));
        assert_eq!(
            n2.observe(&obs(true, ActionSet::ALL)).0,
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
        a.observe(&o0);
        b.observe(&o0);
        let mut o1 = obs(true, ActionSet::ALL);
        o1.state[0] = 1.0;
        o1.state[5] = 0.0;
        let mut req = obs(true, ActionSet::from_bits(0b10110));
        req.state[1] = 0.2;
        a.td.learn_from(&o1);
        let before = a.demonstrate(&req.state, req.valid);
        let _own = a.td.choose(&o1.state, o1.valid);
        b.observe(&o1);
        let after = b.demonstrate(&req.state, req.valid);
        assert_eq!(before, after);
        assert!(before.is_some_and(|x| req.valid.contains(x)));
    }
}

#[cfg(test)]
mod ae_tests {
    use super::*;

    fn peer(aq: f64, bq: f64) -> Peer {
        Peer {
            fitness: 0.0,
            aq,
            bq,
        }
    }

    #[test]
    fn ae_accepts_only_a_clearly_better_advisor() {
        let mine = AeState {
            cq: 0.2,
            aq: 0.2,
            bq: 0.3,
            ..AeState::default()
        };
        // advisor 2 has the best aq; 0.2 < 0.7 · 0.6 and 0.3 < 0.5: accepted
        assert_eq!(
            ae_advisor(
                0,
                &mine,
                &[peer(0.2, 0.3), peer(0.4, 0.9), peer(0.6, 0.5)],
                0.3
            ),
            Some(2)
        );
        // not clearly better: 0.2 < 0.7 · 0.25 fails
        assert_eq!(
            ae_advisor(0, &mine, &[peer(0.2, 0.3), peer(0.25, 0.9)], 0.3),
            None
        );
        // better on average but not on best quality
        assert_eq!(
            ae_advisor(0, &mine, &[peer(0.2, 0.3), peer(0.6, 0.3)], 0.3),
            None
        );
    }

    #[test]
    fn ae_qualities_follow_the_epoch_rules() {
        let mut n = Navigator::new(
            0,
            1,
            &StateLayout::adapted(),
            NavigatorSpec {
                social: Social::Ae,
                ..NavigatorSpec::default()
            },
        );
        for k in 0..10 {
            n.end_mission(k < 4);
        }
        assert!((n.ae.cq - 0.4).abs() < 1e-12);
        assert!((n.ae.aq - 0.3 * 0.4).abs() < 1e-12);
        assert!((n.ae.bq - 0.4).abs() < 1e-12);
        for _ in 0..10 {
            n.end_mission(false);
        }
        assert_eq!(n.ae.cq, 0.0);
        assert!((n.ae.aq - 0.7 * 0.12).abs() < 1e-12);
        assert!((n.ae.bq - 0.99 * 0.4).abs() < 1e-12);
    }
}

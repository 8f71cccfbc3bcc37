//! The agents' state machines (pure): fed the world's observations and teachers' answers,
//! they decide, learn and keep their counters. They know nothing of transports; the process
//! loop (`process`) carries their messages.

use std::collections::VecDeque;

use memas_world::rng::{stream, StreamRng};
use memas_world::{
    Action, ActionSet, Observation, Outcome, Snapshot, StateLayout, Transition, ACTIONS,
};

use crate::external::{checked, decide, Policy, PolicyStep};
use crate::falcon::Falcon;
use crate::learner::{Learner, LearnerKind, QLearner};
use crate::memetic::{fitness, meme_selection, meme_variation, meme_varies};
use crate::mlp::BpQ;
use crate::prediction::{Asker, Predictor};
use crate::scenario::{NavigatorSpec, PtlShare, Social, Variation};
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
    /// Its external policy failed, or answered an action outside the valid set: the agent
    /// ends with [`Navigator::failure`].
    Failed,
}

/// Counters reported at each mission end.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Counters {
    pub demos_requested: u64,
    pub demos_received: u64,
    pub demos_served: u64,
    pub tuples_merged: u64,
}

/// What a navigator knows of every navigator when a mission starts: their last reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peer {
    pub fitness: f64,
    pub aq: f64,
    pub bq: f64,
    /// Can it demonstrate? An external policy that cannot is never chosen as a teacher.
    pub teaches: bool,
}

impl Default for Peer {
    fn default() -> Self {
        Peer {
            fitness: 0.0,
            aq: 0.0,
            bq: 0.0,
            teaches: true,
        }
    }
}

/// Advice Exchange bookkeeping (spec §6).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AeState {
    epoch_successes: u64,
    epoch_missions: u64,
    /// Current, average and best quality.
    pub cq: f64,
    pub aq: f64,
    pub bq: f64,
    pub advisor: Option<usize>,
}

/// The AE acceptance rule (spec §6): advisor j = argmax_{k≠i} aq_k (ties to the lowest index;
/// over the peers that can teach), accepted only if cq_i < (1 − δ)·aq_j and bq_i < bq_j.
pub fn ae_advisor(me: usize, mine: &AeState, peers: &[Peer], delta: f64) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (k, p) in peers.iter().enumerate() {
        if k != me && p.teaches && best.is_none_or(|b| p.aq > peers[b].aq) {
            best = Some(k);
        }
    }
    best.filter(|&j| mine.cq < (1.0 - delta) * peers[j].aq && mine.bq < peers[j].bq)
}

/// A learning tuple (s, a, Qnew).
pub type Tuple = (Vec<f64>, Action, f64);

/// A navigator: TD learning with its own learner, plus the social learning of its mode
/// (MeMAS's memetic operators, Advice Exchange, or Parallel Transfer Learning). Serialisable
/// for checkpoints, but for the predictor (its state goes beside it, see
/// [`crate::prediction::PredictorState`]).
#[derive(serde::Serialize, serde::Deserialize)]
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
    /// The current mission (set by [`Navigator::begin_mission`]).
    mission: u64,
    /// Behaviour prediction (spec §5.2), when the navigator has candidate models.
    #[serde(skip)]
    pub predictor: Option<Predictor>,
    /// A policy outside MeMAS-P in this navigator's place (`external.navigators`): it acts,
    /// learns and teaches itself; fitness, meme selection and the protocol stay ours. Its
    /// state goes beside the checkpoint, as the predictor's does.
    #[serde(skip)]
    pub policy: Option<Box<dyn Policy>>,
    /// The action executed at the previous step of the mission (told to the policy).
    #[serde(skip)]
    executed: Option<Action>,
    /// Why the policy ended this navigator ([`Decision::Failed`]).
    #[serde(skip)]
    pub failure: Option<String>,
    /// The observation an external student asked a teacher on (its field and the action
    /// executed before it), for `Policy::on_demo`.
    #[serde(skip)]
    asked_step: Option<(Observation, Option<Snapshot>, Option<Action>)>,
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
            predictor: None,
            policy: None,
            executed: None,
            failure: None,
            asked_step: None,
            mission: 0,
        }
    }

    /// Put an external policy in this navigator's place.
    pub fn with_policy(mut self, p: Box<dyn Policy>) -> Navigator {
        self.policy = Some(p);
        self
    }

    /// Can this navigator demonstrate? (An external policy may not.)
    pub fn teaches(&self) -> bool {
        self.policy.as_ref().is_none_or(|p| p.teaches())
    }

    /// This navigator as `memas evaluate` runs it: its learner frozen (greedy, taking nothing
    /// in), asking and teaching no one. Behaviour prediction, if it predicts, goes on as in a
    /// run: its confidences move, an online opponent model keeps learning the predators.
    pub fn frozen(mut self) -> Navigator {
        self.td.freeze();
        self.spec.social = Social::None;
        // what it counts from now on is the evaluation's
        self.counters = Counters::default();
        self
    }

    /// Give the navigator its behaviour predictor (its candidate models).
    pub fn with_predictor(mut self, p: Predictor) -> Navigator {
        self.predictor = Some(p);
        self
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
            teaches: self.teaches(),
        }
    }

    /// A mission starts: fix the fitness table for it (spec §4), and at an epoch boundary
    /// re-evaluate the AE advisor (spec §6). `peers[i]` is navigator i's last report.
    pub fn begin_mission(&mut self, mission: u64, peers: &[Peer]) {
        self.mission = mission;
        // a peer that cannot teach is never the fittest (its own entry is its fitness)
        self.fitness_table = peers
            .iter()
            .map(|p| {
                if p.teaches {
                    p.fitness
                } else {
                    f64::NEG_INFINITY
                }
            })
            .collect();
        let own = self.fitness();
        if let Some(me) = self.fitness_table.get_mut(self.index) {
            *me = own;
        }
        let e = self.spec.ae.epoch.max(1);
        if self.spec.social == Social::Ae && mission > 0 && mission.is_multiple_of(e) {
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

    /// Learn from `obs`, then decide (spec §2, Alg. 1; §6 for AE; Alg. 2 when the navigator
    /// predicts, with `snap` the world's snapshot of the observation). Returns the decision
    /// and the tuple just learned if PTL shares it ([`Navigator::shares`]).
    pub fn observe(
        &mut self,
        obs: &Observation,
        snap: Option<&Snapshot>,
    ) -> (Decision, Option<Tuple>) {
        if self.policy.is_some() {
            return (self.observe_external(obs, snap), None);
        }
        let learned = self.td.learn_from(obs).filter(|_| self.shares(obs));
        if let (Some(p), Some(s)) = (&mut self.predictor, snap) {
            p.begin_step(s, self.mission, obs.step);
        }
        if !obs.active {
            self.end_mission(obs.outcome == Some(Outcome::Success));
            return (Decision::Finished, learned);
        }
        if let Some(t) = self.teacher() {
            return (self.ask(obs, t), learned);
        }
        let a = self
            .choose_own(&obs.state, obs.valid, snap)
            .expect("an active agent has a valid action");
        self.td.executed(obs.state.clone(), a);
        (Decision::Act(a), learned)
    }

    /// [`Navigator::observe`] for an external policy: it learns by itself (no tuple); meme
    /// selection and AE choose its teacher as they do ours when it takes demonstrations.
    fn observe_external(&mut self, obs: &Observation, snap: Option<&Snapshot>) -> Decision {
        let step = PolicyStep {
            role: memas_world::Role::Navigator,
            id: self.index,
            mission: self.mission,
            obs,
            executed: self.executed.take(),
            snapshot: snap,
        };
        let learns = self.policy.as_ref().is_some_and(|p| p.learns_from_demos());
        if let Some(t) = self.teacher().filter(|_| obs.active && learns) {
            // told at the demonstration's arrival, with the observation it asked on
            self.asked_step = Some((obs.clone(), snap.cloned(), step.executed));
            return self.ask(obs, t);
        }
        let policy = self.policy.as_mut().expect("an external navigator");
        let answer = decide(policy.as_mut(), &step);
        if !obs.active {
            self.end_mission(obs.outcome == Some(Outcome::Success));
        }
        match answer {
            Ok(Some(a)) => {
                self.executed = Some(a);
                Decision::Act(a)
            }
            Ok(None) => Decision::Finished,
            Err(e) => self.fail(e),
        }
    }

    /// The teacher this navigator's social learning asks at this step, if any: meme
    /// selection's fitter navigator (MeMAS, Alg. 1 line 6), or the AE advisor.
    fn teacher(&self) -> Option<usize> {
        match self.spec.social {
            Social::Memas => {
                meme_selection(&self.fitness_table, self.index, self.spec.teacher_margin)
            }
            Social::Ae => self.ae.advisor,
            Social::None | Social::Ptl => None,
        }
    }

    /// Ask `teacher` for a demonstration on `obs` (then [`Navigator::on_demo`]).
    fn ask(&mut self, obs: &Observation, teacher: usize) -> Decision {
        self.asked = Some((obs.state.clone(), obs.valid));
        self.counters.demos_requested += 1;
        Decision::Ask { teacher }
    }

    fn fail(&mut self, why: String) -> Decision {
        self.failure.get_or_insert(why);
        Decision::Failed
    }

    /// Self learning's ε-greedy choice, over the actions behaviour prediction keeps when an
    /// opponent is near (Alg. 2 lines 11–23).
    fn choose_own(
        &mut self,
        state: &[f64],
        valid: ActionSet,
        snap: Option<&Snapshot>,
    ) -> Option<Action> {
        let filtered = match (&mut self.predictor, snap) {
            (Some(p), Some(s)) => p.filter(s, self.index, valid, Asker::Own),
            _ => None,
        };
        let allowed = filtered.as_ref().map_or(valid, |f| f.allowed);
        let a = self.td.choose(state, allowed)?;
        if let (Some(p), Some(f)) = (&mut self.predictor, filtered) {
            p.commit(f, Asker::Own, a);
        }
        Some(a)
    }

    /// The teacher's answer arrived (meme transmission): vary it (MeMAS only) over the actions
    /// the teacher allowed (Alg. 3: uniform over A′), execute it, and learn it at the next
    /// observation. An answer outside the valid set falls back to self learning.
    pub fn on_demo(&mut self, demo: Action, allowed: ActionSet) -> Option<Action> {
        if let Some(p) = self.policy.as_mut() {
            // an external student executes the demonstration as it came (no meme variation:
            // docs/readings.md), and is told it
            let (_, valid) = self.asked.take()?;
            if !valid.contains(demo) {
                self.failure.get_or_insert(format!(
                    "mission {}: a demonstration outside the valid actions",
                    self.mission
                ));
                return None;
            }
            self.counters.demos_received += 1;
            let (obs, snap, executed) = self.asked_step.take()?;
            let step = PolicyStep {
                role: memas_world::Role::Navigator,
                id: self.index,
                mission: self.mission,
                obs: &obs,
                executed,
                snapshot: snap.as_ref(),
            };
            if let Err(e) = p.on_demo(demo, &step) {
                self.failure
                    .get_or_insert(format!("mission {}: on_demo failed: {e}", self.mission));
                return None;
            }
            self.executed = Some(demo);
            return Some(demo);
        }
        let (state, valid) = self.asked.take()?;
        let a = if valid.contains(demo) {
            self.counters.demos_received += 1;
            if self.spec.social == Social::Memas {
                let within = ActionSet::from_bits(allowed.bits() & valid.bits());
                let pool = if within.contains(demo) { within } else { valid };
                match self.spec.variation {
                    Variation::Uniform => meme_variation(
                        demo,
                        pool,
                        self.spec.variation_prob,
                        &mut self.variation_rng,
                    ),
                    Variation::Own => {
                        if meme_varies(self.spec.variation_prob, &mut self.variation_rng) {
                            self.td.choose(&state, pool).unwrap_or(demo)
                        } else {
                            demo
                        }
                    }
                }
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
    /// valid actions (spec §4; no exploration, no random state) — over the actions its own
    /// behaviour prediction keeps for the student (Alg. 3, §5.3) when it predicts and the
    /// request carries the snapshot. Returns the action and the allowed set.
    pub fn demonstrate(
        &mut self,
        state: &[f64],
        valid: ActionSet,
        request: Option<(&Snapshot, Asker)>,
    ) -> Option<(Action, ActionSet)> {
        if let Some(p) = self.policy.as_mut() {
            if !p.teaches() {
                // never chosen as a teacher (Peer::teaches): a request is not answered, and
                // the student's deadline names this navigator
                return None;
            }
            let answer = p
                .demonstrate(state, valid)
                .map_err(|e| format!("mission {}: demonstrate failed: {e}", self.mission))
                .and_then(|a| {
                    checked(a, valid, "demonstrate")
                        .map_err(|e| format!("mission {}: {e}", self.mission))
                });
            return match answer {
                Ok(a) => {
                    self.counters.demos_served += 1;
                    Some((a, valid))
                }
                Err(e) => {
                    self.failure.get_or_insert(e);
                    None
                }
            };
        }
        let filtered = match (&mut self.predictor, request) {
            (Some(p), Some((s, asker @ Asker::Student { index, .. }))) => {
                p.filter(s, index, valid, asker)
            }
            _ => None,
        };
        let allowed = filtered.as_ref().map_or(valid, |f| f.allowed);
        let mut q = [0.0; ACTIONS];
        self.td.learner.q_values(state, &mut q);
        let a = greedy(&q, allowed)?;
        self.counters.demos_served += 1;
        if let (Some(p), Some(f), Some((_, asker))) = (&mut self.predictor, filtered, request) {
            p.commit(f, asker, a);
        }
        Some((a, allowed))
    }

    /// With `teach_models`: the moves this teacher's model predicted for `asker`'s predators
    /// after its last demonstration for it, to go with the demonstration.
    pub fn demonstrated_moves(&self, asker: Asker) -> Vec<(u32, u8)> {
        match &self.predictor {
            Some(p) if self.spec.prediction.teach_models => p
                .committed_moves(asker)
                .into_iter()
                .map(|(b, a)| (b as u32, a.index() as u8))
                .collect(),
            _ => Vec::new(),
        }
    }

    /// The demonstration of `demo` for this navigator on `snap` came with the teacher's
    /// predicted moves (`teach_models`): its online model learns them.
    pub fn learn_taught(&mut self, snap: &Snapshot, demo: Action, moves: &[(u32, u8)]) {
        let asked_valid = self.asked.as_ref().is_some_and(|(_, v)| v.contains(demo));
        if let Some(p) = self
            .predictor
            .as_mut()
            .filter(|_| self.spec.prediction.teach_models && asked_valid)
        {
            p.learn_taught(snap, self.index, demo, moves);
        }
    }

    /// A student's snapshot of (mission, step) arrived: the outcome of this teacher's
    /// predictions for its previous step ([`Predictor::student_outcome`]).
    pub fn student_outcome(&mut self, student: usize, mission: u64, step: u32, snap: &Snapshot) {
        if let Some(p) = &mut self.predictor {
            p.student_outcome(student, mission, step, snap);
        }
    }

    /// Does PTL share the tuple this navigator learns from `obs` (`[navigator.ptl]`)? Every
    /// one (spec §7), or only those of a mission's outcome; in the transfer period only.
    fn shares(&self, obs: &Observation) -> bool {
        let p = self.spec.ptl;
        self.spec.social == Social::Ptl
            && (p.until == 0 || self.mission < p.until)
            && match p.share {
                PtlShare::Every => true,
                PtlShare::Terminal => obs.transition != Transition::Continue,
            }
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

#[cfg(test)]
mod tests;

#[cfg(test)]
mod ae_tests;

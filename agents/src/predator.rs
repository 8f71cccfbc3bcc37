//! Predators (spec §3.6, §5.1): the scripted `chase` stand-in, TD-FALCON predators learning
//! during pre-training, and frozen pre-trained predators that act greedily with ties to the
//! lowest index — so the navigators' "actual model" predicts them exactly — and can record
//! their ⟨S, A, R⟩ instances (R = their own Q estimate) as the opponent data D.

use memas_world::rng::stream;
use memas_world::{Action, ActionSet, Observation, ACTIONS};
use serde::{Deserialize, Serialize};

use crate::external::{decide, Policy, PolicyStep};
use crate::falcon::Falcon;
use crate::scenario::{PredatorPolicy, PredatorSpec, RecordActions};
use crate::td::{greedy, TdAgent};

/// One recorded opponent instance ⟨S, A, R⟩ (spec §5.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Instance {
    pub state: Vec<f64>,
    pub action: u8,
    /// The predator's own Q estimate for (S, A).
    pub q: f64,
}

/// A pre-trained predator's learning state, as saved by `memas train-predators`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredatorCheckpoint {
    /// The predator's index among the predators.
    pub id: usize,
    /// Root seed and missions of the training run.
    pub seed: u64,
    pub missions: u64,
    pub falcon: Falcon,
}

#[derive(Serialize, Deserialize)]
enum Brain {
    Chase,
    Learn(Box<TdAgent<Falcon>>),
    Frozen {
        falcon: Box<Falcon>,
        record: Option<Vec<Instance>>,
        all_actions: bool,
    },
}

/// A predator's decision maker (serialisable whole: a checkpoint holds it).
#[derive(Serialize, Deserialize)]
pub struct Predator {
    /// Index among the predators.
    pub id: usize,
    brain: Brain,
    missions: u64,
    /// The policy it plays from a mission on (`predator.switch_at`, `switch_to`).
    switch: Option<(u64, Box<Falcon>)>,
    /// Pre-training (`policy = "learn"`): it saves its network at the end. A pre-trained
    /// predator that keeps learning never does: its set is shared by other runs.
    saves: bool,
    /// A policy outside MeMAS-P in this predator's place (`external.predators`); its state
    /// goes beside the checkpoint.
    #[serde(skip)]
    pub policy: Option<Box<dyn Policy>>,
    /// The action executed at the previous step (told to the policy).
    #[serde(skip)]
    executed: Option<Action>,
    /// Why the policy ended this predator.
    #[serde(skip)]
    pub failure: Option<String>,
}

impl Predator {
    /// Predator `id` of a run with root seed `seed`. A frozen predator needs its checkpoint
    /// (`frozen`), and the policy it switches to (`next`) with `spec.switch_at`, loaded by the
    /// caller.
    pub fn new(
        id: usize,
        seed: u64,
        spec: &PredatorSpec,
        frozen: Option<Falcon>,
        next: Option<Falcon>,
    ) -> Predator {
        let brain = match spec.policy {
            PredatorPolicy::Frozen if spec.keep_learning => {
                let mut td = spec.td;
                td.eps_action.initial = td.eps_action.min;
                Brain::Learn(Box::new(TdAgent::new(
                    frozen.expect("a frozen predator is given its checkpoint"),
                    td,
                    stream(seed, "predator", id as u64, "policy-continued"),
                )))
            }
            PredatorPolicy::Chase => Brain::Chase,
            PredatorPolicy::Learn => Brain::Learn(Box::new(TdAgent::new(
                Falcon::new(
                    memas_world::StateLayout::adapted().len(),
                    spec.falcon.clone(),
                ),
                spec.td,
                stream(seed, "predator", id as u64, "policy"),
            ))),
            PredatorPolicy::Frozen => Brain::Frozen {
                falcon: Box::new(frozen.expect("a frozen predator is given its checkpoint")),
                record: (!spec.record.is_empty()).then(Vec::new),
                all_actions: spec.record_actions == RecordActions::Valid,
            },
        };
        Predator {
            id,
            brain,
            missions: 0,
            switch: next
                .filter(|_| spec.switch_at > 0)
                .map(|f| (spec.switch_at, Box::new(f))),
            saves: spec.policy == PredatorPolicy::Learn,
            policy: None,
            executed: None,
            failure: None,
        }
    }

    /// [`Predator::observe`] for an external policy; a failure or an action outside the valid
    /// set is kept in [`Predator::failure`] and answers nothing.
    fn observe_external(&mut self, obs: &Observation) -> Option<Action> {
        // `missions` counts the missions ended before this one (already counted for the last)
        let step = PolicyStep {
            role: memas_world::Role::Predator,
            id: self.id,
            mission: self.missions - (!obs.active) as u64,
            obs,
            executed: self.executed.take(),
            snapshot: None,
        };
        let p = self.policy.as_mut().expect("an external predator");
        match decide(p.as_mut(), &step) {
            Ok(a) => {
                self.executed = a;
                a
            }
            Err(e) => {
                self.failure.get_or_insert(e);
                None
            }
        }
    }

    /// At the first observation of mission `switch_at`, take up the other policy.
    fn maybe_switch(&mut self) {
        if self
            .switch
            .as_ref()
            .is_none_or(|(at, _)| self.missions < *at)
        {
            return;
        }
        let (_, next) = self.switch.take().expect("checked");
        match &mut self.brain {
            Brain::Frozen { falcon, .. } => *falcon = next,
            Brain::Learn(td) => td.learner = *next,
            Brain::Chase => {}
        }
    }

    /// Act on an observation (and, when learning, learn the previous transition first). The
    /// last observation of a mission returns `None`.
    pub fn observe(&mut self, obs: &Observation) -> Option<Action> {
        if !obs.active {
            self.missions += 1;
        } else {
            self.maybe_switch();
        }
        if self.policy.is_some() {
            return self.observe_external(obs);
        }
        match &mut self.brain {
            Brain::Chase => obs.active.then(|| chase(obs)).flatten(),
            Brain::Learn(td) => {
                let a = td.step(obs);
                if !obs.active {
                    td.end_mission();
                }
                a
            }
            Brain::Frozen {
                falcon,
                record,
                all_actions,
            } => {
                if !obs.active {
                    return None;
                }
                let mut q = [0.0; ACTIONS];
                falcon.q_values(&obs.state, &mut q);
                let a = greedy(&q, obs.valid)?;
                if let Some(r) = record {
                    let chosen = ActionSet::from_bits(1 << a.index());
                    for b in if *all_actions { obs.valid } else { chosen }.iter() {
                        r.push(Instance {
                            state: obs.state.clone(),
                            action: b.index() as u8,
                            q: q[b.index()],
                        });
                    }
                }
                Some(a)
            }
        }
    }

    /// Missions this predator has seen end.
    pub fn missions(&self) -> u64 {
        self.missions
    }

    /// Committed F2 nodes (0 for the scripted policy).
    pub fn codes(&self) -> usize {
        match &self.brain {
            Brain::Chase => 0,
            Brain::Learn(td) => td.learner.committed(),
            Brain::Frozen { falcon, .. } => falcon.committed(),
        }
    }

    /// The learning state to save after pre-training (a pre-training predator only).
    pub fn checkpoint(&self, seed: u64) -> Option<PredatorCheckpoint> {
        match &self.brain {
            Brain::Learn(td) if self.saves => Some(PredatorCheckpoint {
                id: self.id,
                seed,
                missions: self.missions,
                falcon: td.learner.clone(),
            }),
            _ => None,
        }
    }

    /// The instances recorded so far (a recording frozen predator only).
    pub fn recorded(&self) -> Option<&[Instance]> {
        match &self.brain {
            Brain::Frozen {
                record: Some(r), ..
            } => Some(r),
            _ => None,
        }
    }
}

/// The chase policy: the action whose new heading points closest to the relative bearing of
/// the nearest active navigator (the bearing one-hot at the end of the state), among the valid
/// ones; ties to the lowest index.
pub fn chase(obs: &Observation) -> Option<Action> {
    let b = obs.state.len().checked_sub(8)?;
    let bearing = obs.state[b..].iter().position(|v| *v == 1.0)? as i32;
    // relative bearing 0..8 → signed eighths in −3..=4; action a turns by a − 2
    let want = if bearing > 4 { bearing - 8 } else { bearing };
    obs.valid
        .iter()
        .min_by_key(|a| ((a.index() as i32 - 2) - want).abs())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::falcon::FalconParams;
    use memas_world::{ActionSet, Transition};

    fn obs(active: bool, valid: ActionSet, reward: f64, transition: Transition) -> Observation {
        crate::fixtures::obs(3, active, valid, reward, transition)
    }

    #[test]
    fn chase_turns_towards_the_bearing() {
        let o = obs(true, ActionSet::ALL, 0.0, Transition::Continue);
        assert_eq!(chase(&o), Some(Action::RIGHT));
        let o = obs(
            true,
            ActionSet::from_bits(0b00111),
            0.0,
            Transition::Continue,
        );
        assert_eq!(chase(&o), Some(Action::FRONT));
    }

    /// A pre-trained predator that keeps learning changes its own network, never its set's
    /// file; one that switches plays the other policy from the switch on.
    #[test]
    fn a_predator_that_keeps_learning_saves_nothing_and_one_that_switches_changes_policy() {
        let learner = PredatorSpec {
            policy: PredatorPolicy::Learn,
            ..PredatorSpec::default()
        };
        let mut p = Predator::new(0, 5, &learner, None, None);
        let a = p
            .observe(&obs(true, ActionSet::ALL, 0.0, Transition::Continue))
            .unwrap();
        p.observe(&obs(false, ActionSet::EMPTY, 1.0, Transition::Success));
        let trained = p.checkpoint(5).unwrap().falcon;
        let keep = PredatorSpec {
            policy: PredatorPolicy::Frozen,
            keep_learning: true,
            ..PredatorSpec::default()
        };
        let mut k = Predator::new(0, 5, &keep, Some(trained.clone()), None);
        k.observe(&obs(true, ActionSet::ALL, 0.0, Transition::Continue));
        k.observe(&obs(false, ActionSet::EMPTY, 0.0, Transition::Failure));
        assert!(
            k.checkpoint(5).is_none(),
            "a shared set is never overwritten"
        );
        // switching at mission 1 to an empty network: mission 0 plays the trained one
        let switch = PredatorSpec {
            policy: PredatorPolicy::Frozen,
            switch_at: 1,
            ..PredatorSpec::default()
        };
        let blank = Falcon::new(trained.state_len(), FalconParams::default());
        let mut s = Predator::new(0, 5, &switch, Some(trained), Some(blank));
        let o = obs(true, ActionSet::ALL, 0.0, Transition::Continue);
        assert_eq!(s.observe(&o), Some(a));
        assert_eq!(s.codes(), 1);
        s.observe(&obs(false, ActionSet::EMPTY, 0.0, Transition::Failure));
        s.observe(&o);
        assert_eq!(s.codes(), 0, "the other policy from mission 1 on");
    }

    #[test]
    fn a_learning_predator_learns_a_capture_and_its_frozen_copy_replays_it_greedily() {
        let spec = PredatorSpec {
            policy: PredatorPolicy::Learn,
            ..PredatorSpec::default()
        };
        let mut p = Predator::new(0, 5, &spec, None, None);
        let a = p
            .observe(&obs(true, ActionSet::ALL, 0.0, Transition::Continue))
            .unwrap();
        // the capture: reward 1, terminal success, then the mission's last observation
        p.observe(&obs(false, ActionSet::EMPTY, 1.0, Transition::Success));
        assert_eq!(p.codes(), 1);
        let ck = p.checkpoint(5).unwrap();
        assert_eq!((ck.id, ck.missions), (0, 1));
        let frozen = PredatorSpec {
            policy: PredatorPolicy::Frozen,
            record: "data".into(),
            ..PredatorSpec::default()
        };
        let mut f = Predator::new(0, 5, &frozen, Some(ck.falcon.clone()), None);
        let o = obs(true, ActionSet::ALL, 0.0, Transition::Continue);
        assert_eq!(f.observe(&o), Some(a));
        assert_eq!(f.observe(&o), Some(a), "frozen and greedy: no exploration");
        let rec = f.recorded().unwrap();
        assert_eq!(rec.len(), 2);
        let mut all = Predator::new(
            0,
            5,
            &PredatorSpec {
                record_actions: RecordActions::Valid,
                ..frozen.clone()
            },
            Some(ck.falcon.clone()),
            None,
        );
        all.observe(&o);
        assert_eq!(
            all.recorded().unwrap().len(),
            5,
            "one instance per valid action"
        );
        assert_eq!(rec[0].action, a.index() as u8);
        assert!(
            rec[0].q > 0.5,
            "R is the predator's Q estimate, {}",
            rec[0].q
        );
        assert!(f.checkpoint(5).is_none());
    }
}

//! What a navigator's predictor was asked, and what the predators then did: the query log
//! (`navigator.prediction.queries = DIR`), and the replay that scores an online model on it
//! (`memas models --queries FILE`).
//!
//! The log holds, in the order the predictor met them, every checked prediction — a detected
//! predator's view after the navigator's virtual move, its valid moves, the move the live model
//! answered and the move the predator then made — and every predator move the online model
//! learnt from (observed, or taught by a demonstration). Replaying it through an
//! [`OnlineModel`] asks the model each query with exactly the moves the live model had learnt
//! before it (predict, then update): the benchmark a fallback for unseen views must win on,
//! measured on the views that are asked about rather than on D's own distribution.

use std::time::{Duration, Instant};

use memas_world::observed::ObservedMove;
use memas_world::{Action, ActionSet, Cell, PhaseView};
use serde::{Deserialize, Serialize};

use crate::model::OpponentModel;
use crate::online::{OnlineModel, Part};

/// One event of a query log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum QueryEvent {
    /// A checked prediction: predator `opponent` seeing `state` with `valid` moves, the move
    /// the live model answered (`None`: it had none), and the move the predator made.
    Asked {
        /// The mission the prediction was made in.
        mission: u64,
        opponent: u32,
        state: Vec<f64>,
        valid: ActionSet,
        answered: Option<Action>,
        actual: Action,
        /// Whether the predator's move took it to the cell the navigator moved to: a capture
        /// threat, the move the filter exists for.
        threat: bool,
        /// Whether the live model was the online model.
        online: bool,
    },
    /// A prediction for one of the navigator's virtual moves (Alg. 2's filter; the move made
    /// or not): predator `opponent`'s view after the virtual move, the move the live model
    /// answered, and the predator's moves that would reach the navigator's cell (`capture`;
    /// empty when none can). Whether a model calls the move dangerous is whether its answer is
    /// in `capture`; with the predators' own networks as the live model (`actual`) its answer
    /// is the reference a fallback is judged against.
    Virtual {
        mission: u64,
        opponent: u32,
        state: Vec<f64>,
        valid: ActionSet,
        answered: Option<Action>,
        capture: ActionSet,
    },
    /// A predator move the online model learns: observed (`near`: a navigator was within the
    /// radius + 1 of the predator) or taught by a demonstration.
    Learnt {
        opponent: u32,
        state: Vec<f64>,
        /// The predator's valid moves (observed moves: the drift detector's check uses them).
        valid: ActionSet,
        action: Action,
        near: bool,
        taught: bool,
    },
}

/// A navigator's query log over a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct QueryLog {
    pub seed: u64,
    pub navigator: u32,
    pub events: Vec<QueryEvent>,
}

impl QueryLog {
    /// A log another build or a hand wrote can hold anything the codec can: every event must
    /// name one of `predators` and hold a state of `state_len` entries, or the log is refused
    /// (an index of 4·10⁹ would make a model of as many predators).
    pub fn check(&self, predators: usize, state_len: usize) -> Result<(), String> {
        for (k, e) in self.events.iter().enumerate() {
            let (opponent, state) = match e {
                QueryEvent::Asked {
                    opponent, state, ..
                }
                | QueryEvent::Virtual {
                    opponent, state, ..
                }
                | QueryEvent::Learnt {
                    opponent, state, ..
                } => (*opponent as usize, state),
            };
            if opponent >= predators || state.len() != state_len {
                return Err(format!(
                    "event {k}: predator {opponent} with a state of {} entries (a log of at most {predators} predators and states of {state_len})",
                    state.len()
                ));
            }
        }
        Ok(())
    }

    /// A predator move observed, `near` a navigator or not.
    pub fn observed(&mut self, opponent: usize, m: &ObservedMove, near: bool) {
        self.events.push(QueryEvent::Learnt {
            opponent: opponent as u32,
            state: m.view.state.clone(),
            valid: m.view.valid,
            action: m.action,
            near,
            taught: false,
        });
    }

    /// A predator move a demonstration taught.
    pub fn taught(&mut self, opponent: usize, state: &[f64], action: Action) {
        self.events.push(QueryEvent::Learnt {
            opponent: opponent as u32,
            state: state.to_vec(),
            valid: ActionSet::ALL,
            action,
            near: true,
            taught: true,
        });
    }

    /// The live model `answered` for predator `opponent`'s `view` after the navigator's
    /// virtual move to `to` in `mission`. A move into the predator's own cell is not kept:
    /// it fails whatever any model says.
    pub fn virtual_move(
        &mut self,
        mission: u64,
        opponent: usize,
        view: &PhaseView,
        answered: Option<Action>,
        to: Cell,
    ) {
        if to == view.cell {
            return;
        }
        let mut capture = ActionSet::EMPTY;
        for a in view.valid.iter().filter(|a| view.destination(*a) == to) {
            capture.insert(a);
        }
        self.events.push(QueryEvent::Virtual {
            mission,
            opponent: opponent as u32,
            state: view.state.clone(),
            valid: view.valid,
            answered,
            capture,
        });
    }

    /// Checked predictions of missions `from` on, and those the live model got right.
    pub fn live(&self, from: u64) -> (u64, u64) {
        self.events.iter().fold((0, 0), |(n, h), e| match e {
            QueryEvent::Asked {
                mission,
                answered,
                actual,
                ..
            } if *mission >= from => (n + 1, h + u64::from(*answered == Some(*actual))),
            _ => (n, h),
        })
    }
}

/// A model's score on a query log.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Replay {
    /// Queries asked, and answered right.
    pub asked: u64,
    pub hits: u64,
    /// Per part of an online model that answered ([`crate::online::Part::ALL`]'s order):
    /// (asked, hit).
    pub parts: [(u64, u64); 3],
    /// The capture threats among the queries: (asked, hit).
    pub threats: (u64, u64),
    /// Over the virtual moves: the live model's answer a capture, and the model's too; the
    /// live model's not, and the model's not.
    pub dangers: (u64, u64),
    pub safe: (u64, u64),
    /// Wall time of the predictions, and of the learning.
    pub predict: Duration,
    pub learn: Duration,
    /// Moves learnt, and virtual moves asked.
    pub learnt: u64,
    pub virtual_moves: u64,
    /// Queries and virtual moves answered otherwise than the live model did (0 when the live
    /// model was this online model with these settings).
    pub disagreements: u64,
}

fn add(a: &mut (u64, u64), b: (u64, u64)) {
    a.0 += b.0;
    a.1 += b.1;
}

impl Replay {
    pub fn accuracy(&self) -> f64 {
        self.hits as f64 / self.asked.max(1) as f64
    }

    /// Mean wall time of one prediction.
    pub fn per_prediction(&self) -> Duration {
        self.predict / (self.asked + self.virtual_moves).max(1) as u32
    }

    /// Mean wall time of learning one move.
    pub fn per_move(&self) -> Duration {
        self.learn / self.learnt.max(1) as u32
    }

    /// The score over this log and another's.
    pub fn add(&mut self, o: &Replay) {
        self.asked += o.asked;
        self.hits += o.hits;
        for (p, q) in self.parts.iter_mut().zip(o.parts) {
            add(p, q);
        }
        add(&mut self.threats, o.threats);
        add(&mut self.dangers, o.dangers);
        add(&mut self.safe, o.safe);
        self.predict += o.predict;
        self.learn += o.learn;
        self.learnt += o.learnt;
        self.virtual_moves += o.virtual_moves;
        self.disagreements += o.disagreements;
    }
}

/// A model a log is replayed through: how it answers, and what it learns from the log's moves.
pub trait Replayed {
    /// Its answer for predator `opponent` seeing `state` among `valid`, and the part of an
    /// online model that gave it.
    fn answer(
        &self,
        opponent: usize,
        state: &[f64],
        valid: ActionSet,
    ) -> Option<(Action, Option<Part>)>;
    /// A move the live online model learnt: observed (`taught` false: tracked by the drift
    /// detector first, as live) or taught by a demonstration. A frozen model learns nothing.
    fn learnt(
        &mut self,
        _opponent: usize,
        _state: &[f64],
        _valid: ActionSet,
        _action: Action,
        _near: bool,
        _taught: bool,
    ) {
    }
}

impl Replayed for OnlineModel {
    fn answer(
        &self,
        opponent: usize,
        state: &[f64],
        valid: ActionSet,
    ) -> Option<(Action, Option<Part>)> {
        self.predict_part(opponent, state, valid)
            .map(|(a, part)| (a, Some(part)))
    }
    fn learnt(
        &mut self,
        opponent: usize,
        state: &[f64],
        valid: ActionSet,
        action: Action,
        near: bool,
        taught: bool,
    ) {
        if !taught {
            let hit = self.predict(opponent, state, valid) == Some(action);
            self.track(opponent, hit);
        }
        self.learn(opponent, state, action, near);
    }
}

/// An offline candidate, asked the log's queries and learning nothing.
pub struct Frozen<'a>(pub &'a dyn OpponentModel);

impl Replayed for Frozen<'_> {
    fn answer(
        &self,
        opponent: usize,
        state: &[f64],
        valid: ActionSet,
    ) -> Option<(Action, Option<Part>)> {
        self.0.predict(opponent, state, valid).map(|a| (a, None))
    }
}

/// Replay `log` through `model` as the live predictor did: a query is predicted with what the
/// model had learnt before it; an observed move is first tracked (the drift detector's
/// predict-then-update outcome) and then learnt; a taught move is learnt. Only the queries of
/// missions `from` on are scored (all are learnt from).
pub fn replay(log: &QueryLog, model: &mut impl Replayed, from: u64) -> Replay {
    let mut r = Replay::default();
    for e in &log.events {
        match e {
            QueryEvent::Asked {
                mission,
                opponent,
                state,
                valid,
                actual,
                threat,
                answered,
                ..
            } if *mission >= from => {
                let t0 = Instant::now();
                let got = model.answer(*opponent as usize, state, *valid);
                r.predict += t0.elapsed();
                let hit = got.map(|g| g.0) == Some(*actual);
                r.asked += 1;
                r.hits += u64::from(hit);
                r.disagreements += u64::from(got.map(|g| g.0) != *answered);
                // (as live: an answer of none is counted under no part)
                if let Some((_, Some(part))) = got {
                    add(&mut r.parts[part as usize], (1, u64::from(hit)));
                }
                if *threat {
                    add(&mut r.threats, (1, u64::from(hit)));
                }
            }
            QueryEvent::Virtual {
                mission,
                opponent,
                state,
                valid,
                answered,
                capture,
            } if *mission >= from => {
                let t0 = Instant::now();
                let got = model.answer(*opponent as usize, state, *valid).map(|g| g.0);
                r.predict += t0.elapsed();
                r.virtual_moves += 1;
                r.disagreements += u64::from(got != *answered);
                let (live, got) = (danger(*capture, *answered), danger(*capture, got));
                add(
                    if live { &mut r.dangers } else { &mut r.safe },
                    (1, u64::from(got == live)),
                );
            }
            QueryEvent::Asked { .. } | QueryEvent::Virtual { .. } => {}
            QueryEvent::Learnt {
                opponent,
                state,
                valid,
                action,
                near,
                taught,
            } => {
                let t0 = Instant::now();
                model.learnt(*opponent as usize, state, *valid, *action, *near, *taught);
                r.learn += t0.elapsed();
                r.learnt += 1;
            }
        }
    }
    r
}

/// Whether a predicted move is one of the moves that capture.
pub fn danger(capture: ActionSet, a: Option<Action>) -> bool {
    a.is_some_and(|a| capture.contains(a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::classic_state as state;
    use crate::scenario::{OnlineFallback, OnlineForget};
    use memas_world::StateLayout;

    /// A log made as the live predictor makes one — each step a query answered by the live
    /// model, then the observed move tracked and learnt — of a predator that changes its
    /// moves half-way: the replay with the live settings answers as the live model did, the
    /// drift detector's reset included; without forgetting it does not.
    #[test]
    fn a_replay_with_the_live_settings_answers_as_the_live_model_did() {
        let model = |forget| {
            OnlineModel::new(&StateLayout::classic(), 1.0, 0.9, OnlineFallback::Aram)
                .with_forget(forget)
        };
        let mut live = model(OnlineForget::Ddm);
        let mut log = QueryLog::default();
        for t in 0..4000usize {
            let (k, a) = (
                t % 40,
                if t < 2000 {
                    Action::LEFT
                } else {
                    Action::RIGHT
                },
            );
            let answered = live.predict(0, &state(k), ActionSet::ALL);
            log.events.push(QueryEvent::Asked {
                mission: t as u64 / 10,
                opponent: 0,
                state: state(k),
                valid: ActionSet::ALL,
                answered,
                actual: a,
                threat: false,
                online: true,
            });
            live.track(0, answered == Some(a));
            live.learn(0, &state(k), a, true);
            log.events.push(QueryEvent::Learnt {
                opponent: 0,
                state: state(k),
                valid: ActionSet::ALL,
                action: a,
                near: true,
                taught: false,
            });
        }
        assert_eq!(
            live.counters.resets, 1,
            "the predator's change was detected"
        );
        let same = replay(&log, &mut model(OnlineForget::Ddm), 0);
        assert_eq!((same.disagreements, same.hits), (0, log.live(0).1));
        let other = replay(&log, &mut model(OnlineForget::None), 0);
        assert!(other.disagreements > 0);
        // queries before mission 200 are learnt from, not scored
        assert_eq!(replay(&log, &mut model(OnlineForget::Ddm), 200).asked, 2000);
        assert!(log.check(1, 18).is_ok());
        assert!(log.check(1, 38).is_err() && QueryLog::default().check(0, 38).is_ok());
    }
}

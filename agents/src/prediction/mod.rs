//! Behaviour prediction (spec §5): the per-step prediction of Alg. 2 (§5.2) over a navigator's
//! candidate models ([`crate::candidates`], and the online model of [`crate::online`]) — detect
//! the predators within the radius, choose a model ε-greedily by confidence, predict each
//! detected predator's reply to each of the navigator's virtual moves, discard the moves that
//! get it caught, and score the model when the predators have actually moved.
//!
//! Architecture invariant: the virtual moves go through the world crate's own rules
//! ([`Snapshot::with_move`], [`Snapshot::phase_view`]); nothing here restates them.
//!
//! Determinism: a teacher may serve several students' requests for one step in any arrival
//! order, so everything a prediction reads is fixed per step — the confidences and `eps_model`
//! are frozen when the agent's own observation of the step arrives ([`Predictor::begin_step`]),
//! a request's random model choice draws from a stream named after (mission, step, student),
//! and the scores are applied at the next step in a canonical order (own first, then by
//! student).

use std::time::{Duration, Instant};

use memas_world::observed::observed_moves;
use memas_world::rng::{stream, StreamRng};
use memas_world::{Action, ActionSet, Cell, Role, Snapshot, StateLayout, ACTIONS};
use rand::Rng;

pub use crate::candidates::{accuracy, build_models, ActualModel, FalconModel, MlpModel, Training};
use crate::model::OpponentModel;
use crate::online::{OnlineModel, Part};
use crate::queries::QueryLog;
use crate::scenario::{AfterEnd, PredictionScore, PredictionSpec, TeacherChoice};
use crate::td::EpsSchedule;

mod checkpoint;
mod learning;
mod score;

pub use checkpoint::PredictorState;

/// Behaviour prediction counters (Table 3).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PredictionCounters {
    /// PN: prediction events, own and as a teacher.
    pub predictions: u64,
    /// PT: wall time in the prediction loop.
    pub time: Duration,
    /// MT: wall time of candidate training.
    pub train: Duration,
    /// Scored predictions that were right / wrong.
    pub hits: u64,
    pub misses: u64,
    /// Actions discarded as failing.
    pub discarded: u64,
    /// Exact-move accuracy (predict-then-score; per model in [`Predictor::model_moves`],
    /// in total [`Predictor::moves`]), separate from the confidence score whatever
    /// `navigator.prediction.score` is: the checked predictions by predicted and actual move,
    /// `confusion[predicted][actual]`.
    pub confusion: [[u64; ACTIONS]; ACTIONS],
    /// Predator moves reconstructed from consecutive snapshots, and those that could not be.
    pub observed_moves: u64,
    pub skipped_moves: u64,
    /// The online model's predict-then-update accuracy over every observed predator move.
    pub online_checked: u64,
    pub online_hits: u64,
    /// The online model's checked predictions by the part that answered ([`Part::ALL`]'s
    /// order): (checked, hit).
    pub online_parts: [(u64, u64); 3],
    /// Predator moves taught by teachers' demonstrations and learnt, and refused.
    pub taught_moves: u64,
    pub taught_refused: u64,
}

/// The body index of a snapshot's first predator: predator k is body `first_predator + k`.
fn first_predator(snap: &Snapshot) -> usize {
    snap.bodies
        .iter()
        .position(|b| b.role == Role::Predator)
        .unwrap_or(0)
}

/// Who a prediction is made for.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub enum Asker {
    /// The agent itself.
    Own,
    /// A student's request for (mission, step).
    Student {
        index: usize,
        mission: u64,
        step: u32,
    },
}

/// The result of one prediction event: the allowed actions, and for each action the
/// predicted cells of the detected opponents (body index, cell).
#[derive(Debug, Clone)]
pub struct Filtered {
    pub allowed: ActionSet,
    model: usize,
    subject: usize,
    /// The subject's cell and heading before its move.
    from: (Cell, memas_world::Heading),
    predicted: [Vec<Predicted>; ACTIONS],
    /// The snapshot predicted from, kept for a student's prediction (see [`Pending::before`]).
    before: Option<Snapshot>,
}

/// One detected opponent's predicted move: its body index, its move (`None`: the model had
/// none, the opponent is taken to stay) and the cell it leads to.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Predicted {
    body: usize,
    action: Option<Action>,
    cell: Cell,
    /// The part of the online model that answered (`None` for an offline model).
    part: Option<Part>,
    /// The opponent's view and valid moves the prediction was made from, kept only while a
    /// query log is written (never in a checkpoint: a run with a query log is not resumed).
    #[serde(skip)]
    view: Option<(Vec<f64>, ActionSet)>,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Pending {
    /// The (mission, step) the prediction was made for.
    at: (u64, u32),
    asker: Asker,
    model: usize,
    subject: usize,
    /// Where the chosen action takes the subject: a student may vary a demonstration, and a
    /// prediction made for a move it did not make is not checked against the predator's.
    destination: Cell,
    predicted: Vec<Predicted>,
    /// For a student's prediction: the snapshot it was made from, and the one after the step
    /// when the student sent it ([`Predictor::student_outcome`]) — a teacher whose own mission
    /// has ended scores its predictions on these, the predators' moves reconstructed from the
    /// pair.
    before: Option<Snapshot>,
    outcome: Option<Snapshot>,
}

/// A predator move a teacher's demonstration taught, waiting for the agent's next step.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Taught {
    opponent: usize,
    state: Vec<f64>,
    action: Action,
}

/// One agent's behaviour prediction state: its models, their confidences, `eps_model`.
pub struct Predictor {
    /// The offline candidates; the online model, when there is one, is model `models.len()`.
    models: Vec<Box<dyn OpponentModel>>,
    online: Option<OnlineModel>,
    /// Per model (online last): exact-move predictions checked, and hit.
    model_moves: Vec<(u64, u64)>,
    /// The agent's previous snapshot and its (mission, step): the predators' moves since are
    /// reconstructed from it. Never in a checkpoint: one is taken at a mission's start, when
    /// the previous snapshot is of another mission.
    last: Option<((u64, u32), Snapshot)>,
    conf: Vec<i32>,
    /// `eps_model` as frozen for the current step, and the prediction events since.
    eps_model: f64,
    events: u64,
    schedule: EpsSchedule,
    radius: i32,
    limit: i32,
    score: PredictionScore,
    seed: u64,
    index: usize,
    rng: StreamRng,
    pending: Vec<Pending>,
    /// Moves taught by demonstrations since the agent's last step, learnt at its next.
    taught: Vec<Taught>,
    /// (mission, step) of the agent's own current observation.
    now: (u64, u32),
    layout: StateLayout,
    teacher_choice: TeacherChoice,
    after_end: AfterEnd,
    /// What the predictor was asked and learnt, when `navigator.prediction.queries` is set.
    queries: Option<QueryLog>,
    pub counters: PredictionCounters,
}

impl Predictor {
    /// Navigator `index`'s predictor over `models` (trained in `train` wall time), and the
    /// online model after them when `spec.online`.
    pub fn new(
        index: usize,
        seed: u64,
        spec: &PredictionSpec,
        models: Vec<Box<dyn OpponentModel>>,
        train: Duration,
    ) -> Predictor {
        let layout = StateLayout::adapted();
        let online = spec.online.then(|| {
            OnlineModel::new(
                &layout,
                spec.online_decay,
                spec.online_vigilance,
                spec.online_fallback,
            )
            .with_forget(spec.online_forget)
        });
        let n = models.len() + online.is_some() as usize;
        Predictor {
            conf: vec![0; n],
            model_moves: vec![(0, 0); n],
            models,
            online,
            last: None,
            eps_model: spec.eps_model.initial,
            events: 0,
            schedule: spec.eps_model,
            radius: spec.radius,
            limit: spec.conf_limit,
            score: spec.score,
            seed,
            index,
            rng: stream(seed, "navigator", index as u64, "model-choice"),
            pending: Vec::new(),
            taught: Vec::new(),
            now: (0, 0),
            layout,
            teacher_choice: spec.teacher_choice,
            after_end: spec.after_end,
            queries: (!spec.queries.is_empty()).then(|| QueryLog {
                seed,
                navigator: index as u32,
                events: Vec::new(),
            }),
            counters: PredictionCounters {
                train,
                ..PredictionCounters::default()
            },
        }
    }

    pub fn eps_model(&self) -> f64 {
        self.eps_model
    }

    /// Model `k`: an offline candidate, or the online model after them.
    fn model(&self, k: usize) -> &dyn OpponentModel {
        match self.models.get(k) {
            Some(m) => m.as_ref(),
            None => self
                .online
                .as_ref()
                .expect("model index within the candidates"),
        }
    }

    fn len(&self) -> usize {
        self.conf.len()
    }

    #[cfg(test)]
    pub fn model_names(&self) -> Vec<String> {
        (0..self.len())
            .map(|k| self.model(k).name().to_string())
            .collect()
    }

    pub fn codes(&self) -> Vec<usize> {
        (0..self.len()).map(|k| self.model(k).codes()).collect()
    }

    /// Per model (online last): exact-move predictions checked, and hit.
    pub fn model_moves(&self) -> &[(u64, u64)] {
        &self.model_moves
    }

    /// Exact-move predictions checked, and hit, over all models.
    pub fn moves(&self) -> (u64, u64) {
        self.model_moves
            .iter()
            .fold((0, 0), |s, m| (s.0 + m.0, s.1 + m.1))
    }

    pub fn online(&self) -> Option<&OnlineModel> {
        self.online.as_ref()
    }

    /// The query log, when `navigator.prediction.queries` is set.
    pub fn queries(&self) -> Option<&QueryLog> {
        self.queries.as_ref()
    }

    /// The agent's observation of (mission, step) arrived with `snap` (the predators have
    /// moved): reconstruct the predators' moves since the previous step's snapshot; score the
    /// predictions made for the previous step (own first, then by student), by the
    /// confidence score and by the exact move — and those made for a student while this
    /// agent's own mission was over, on the outcome the student sent
    /// ([`Predictor::student_outcome`]; without one they are dropped); let the online model learn the moves (after it
    /// was scored on them: predict, then update); then freeze the confidences and
    /// `eps_model` for this step.
    pub fn begin_step(&mut self, snap: &Snapshot, mission: u64, step: u32) {
        self.now = (mission, step);
        let moves = match self.last.take() {
            Some((at, before)) if step > 0 && at == (mission, step - 1) => {
                let o = observed_moves(&before, snap, &self.layout);
                self.counters.observed_moves += o.moves.len() as u64;
                self.counters.skipped_moves += o.skipped;
                o.moves
            }
            _ => Vec::new(),
        };
        let mut pending = std::mem::take(&mut self.pending);
        // the previous step's predictions, and those of an earlier step whose outcome a
        // student sent (made after this agent's own mission had ended); the others cannot be
        // scored and are dropped
        let previous = |p: &Pending| step > 0 && p.at == (mission, step - 1);
        pending.retain(|p| previous(p) || p.outcome.is_some());
        pending.sort_by_key(|p| p.asker);
        for mut p in pending {
            if previous(&p) {
                self.score(&p, snap, &moves);
            } else if let (Some(before), Some(after)) = (p.before.take(), p.outcome.take()) {
                let late = observed_moves(&before, &after, &self.layout).moves;
                self.score(&p, &after, &late);
            }
        }
        // a prediction is asked for when a navigator is within the radius and moves one cell:
        // the predator's view then has a navigator within radius + 1
        let radius = self.radius;
        let near = |m: &memas_world::observed::ObservedMove| {
            m.nearest_navigator.is_some_and(|d| d <= radius + 1)
        };
        let first = first_predator(snap);
        if let Some(log) = self.queries.as_mut() {
            for t in &self.taught {
                log.taught(t.opponent, &t.state, t.action);
            }
            for m in &moves {
                log.observed(m.body - first, m, near(m));
            }
        }
        if let Some(online) = self.online.as_mut() {
            // the moves demonstrations taught since the last step, in the order they came
            // (a student gets one demonstration per step)
            for t in std::mem::take(&mut self.taught) {
                online.learn(t.opponent, &t.state, t.action, true);
            }
            for m in &moves {
                let o = m.body - first;
                let hit = online.predict(o, &m.view.state, m.view.valid) == Some(m.action);
                self.counters.online_checked += 1;
                self.counters.online_hits += hit as u64;
                online.track(o, hit);
                online.learn(o, &m.view.state, m.action, near(m));
            }
        }
        self.last = Some(((mission, step), snap.clone()));
        for _ in 0..self.events {
            self.eps_model = self.schedule.next(self.eps_model);
        }
        self.events = 0;
    }

    /// Student `student`'s snapshot of (mission, step) arrived, with its next request or with
    /// its report when its mission ended there: the outcome of the predictions made for its
    /// previous step. Kept with them, and scored at this agent's next step — where this agent
    /// still observes the mission its own snapshot scores them, so the outcome is used only for
    /// the predictions its own observations cannot reach (`after_end = "score"`).
    pub fn student_outcome(&mut self, student: usize, mission: u64, step: u32, snap: &Snapshot) {
        if self.after_end == AfterEnd::Drop || step == 0 {
            return;
        }
        let asker = Asker::Student {
            index: student,
            mission,
            step: step - 1,
        };
        for p in self.pending.iter_mut().filter(|p| p.asker == asker) {
            p.outcome.get_or_insert_with(|| snap.clone());
        }
    }

    /// The moves this agent's model predicted for `asker`'s detected predators after the move
    /// it chose (its last committed prediction for `asker`): (body, action) each.
    pub fn committed_moves(&self, asker: Asker) -> Vec<(usize, Action)> {
        self.pending
            .iter()
            .rev()
            .find(|p| p.asker == asker)
            .map_or(Vec::new(), |p| {
                p.predicted
                    .iter()
                    .filter_map(|q| Some((q.body, q.action?)))
                    .collect()
            })
    }

    /// The detected opponents of body `subject`: predators within the radius (spec §9 #1).
    fn detected(&self, snap: &Snapshot, subject: usize) -> Vec<usize> {
        let me = snap.bodies[subject].cell;
        snap.bodies
            .iter()
            .enumerate()
            .filter(|(_, b)| b.role == Role::Predator && b.cell.chebyshev(me) <= self.radius)
            .map(|(o, _)| o)
            .collect()
    }

    /// Alg. 2 lines 11–22 for body `subject` of `snap` with `valid` actions: `None` when no
    /// opponent is detected, else the allowed actions (all of `valid` if every one fails).
    pub fn filter(
        &mut self,
        snap: &Snapshot,
        subject: usize,
        valid: ActionSet,
        asker: Asker,
    ) -> Option<Filtered> {
        if subject >= snap.bodies.len() || valid.is_empty() {
            return None;
        }
        let opponents = self.detected(snap, subject);
        if opponents.is_empty() {
            return None;
        }
        let t0 = Instant::now();
        let first = first_predator(snap);
        let model = self.choose_model(asker);
        self.events += 1;
        self.counters.predictions += 1;
        let mut allowed = ActionSet::EMPTY;
        let mut predicted: [Vec<Predicted>; ACTIONS] = Default::default();
        for a in valid.iter() {
            let moved = snap.with_move(subject, a);
            let p = moved.bodies[subject].cell;
            let mut ok = true;
            for &o in &opponents {
                let view = moved.phase_view(o, &self.layout);
                let (action, part) = match (model == self.models.len(), &self.online) {
                    (true, Some(online)) => online
                        .predict_part(o - first, &view.state, view.valid)
                        .map_or((None, None), |(a, part)| (Some(a), Some(part))),
                    _ => (
                        self.model(model)
                            .predict(o - first, &view.state, view.valid),
                        None,
                    ),
                };
                let q = action.map_or(view.cell, |ao| view.destination(ao));
                if q == p || p == view.cell {
                    ok = false;
                }
                if let Some(log) = self.queries.as_mut() {
                    let mission = match asker {
                        Asker::Own => self.now.0,
                        Asker::Student { mission, .. } => mission,
                    };
                    log.virtual_move(mission, o - first, &view, action, p);
                }
                predicted[a.index()].push(Predicted {
                    body: o,
                    action,
                    cell: q,
                    part,
                    view: self.queries.is_some().then_some((view.state, view.valid)),
                });
            }
            if ok {
                allowed.insert(a);
            } else {
                self.counters.discarded += 1;
            }
        }
        if allowed.is_empty() {
            allowed = valid;
        }
        self.counters.time += t0.elapsed();
        let me = &snap.bodies[subject];
        Some(Filtered {
            allowed,
            model,
            subject,
            from: (me.cell, me.heading),
            predicted,
            before: (matches!(asker, Asker::Student { .. }) && self.after_end == AfterEnd::Score)
                .then(|| snap.clone()),
        })
    }

    /// Keep the predictions for the action actually chosen, to be scored next step.
    pub fn commit(&mut self, f: Filtered, asker: Asker, chosen: Action) {
        let Filtered {
            model,
            subject,
            from,
            mut predicted,
            before,
            ..
        } = f;
        let at = match asker {
            Asker::Own => self.now,
            Asker::Student { mission, step, .. } => (mission, step),
        };
        self.pending.push(Pending {
            at,
            asker,
            model,
            subject,
            destination: chosen.apply(from.0, from.1).0,
            predicted: std::mem::take(&mut predicted[chosen.index()]),
            before,
            outcome: None,
        });
    }

    /// Model choice (spec §5.2, §10 #1): with probability `eps_model` a uniform model, else
    /// the most confident (ties to the lowest index).
    fn choose_model(&mut self, asker: Asker) -> usize {
        let n = self.len();
        if n == 1 {
            return 0;
        }
        let mut best = 0;
        for k in 1..n {
            if self.conf[k] > self.conf[best] {
                best = k;
            }
        }
        let eps = self.eps_model;
        if self.teacher_choice == TeacherChoice::Greedy && asker != Asker::Own {
            return best;
        }
        let mut request;
        let rng = match asker {
            Asker::Own => &mut self.rng,
            Asker::Student {
                index,
                mission,
                step,
            } => {
                request = stream(
                    self.seed,
                    "navigator",
                    self.index as u64,
                    &format!("model-choice/{mission}/{step}/{index}"),
                );
                &mut request
            }
        };
        if rng.random::<f64>() < eps {
            rng.random_range(0..n)
        } else {
            best
        }
    }
}

#[cfg(test)]
mod tests;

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

use memas_world::observed::{observed_moves, ObservedMove};
use memas_world::rng::{stream, StreamRng};
use memas_world::{Action, ActionSet, Cell, Outcome, Role, Snapshot, StateLayout, ACTIONS};
use rand::Rng;

pub use crate::candidates::{
    accuracy, build_models, ActualModel, FalconModel, MlpModel, ModelName, OpponentModel, Training,
    FALCON_CANDIDATES,
};
use crate::online::{OnlineModel, Part};
use crate::scenario::{AfterEnd, PredictionScore, PredictionSpec, TeacherChoice};
use crate::td::EpsSchedule;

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
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct Predicted {
    body: usize,
    action: Option<Action>,
    cell: Cell,
    /// The part of the online model that answered (`None` for an offline model).
    part: Option<Part>,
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

/// What of a [`Predictor`] changes during a run (a checkpoint holds it; the models are a
/// function of D and the seed, rebuilt on restore).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct PredictorState {
    conf: Vec<i32>,
    eps_model: f64,
    events: u64,
    rng: StreamRng,
    pending: Vec<Pending>,
    now: (u64, u32),
    counters: PredictionCounters,
    model_moves: Vec<(u64, u64)>,
    online: Option<OnlineModel>,
    taught: Vec<Taught>,
}

/// A predator move a teacher's demonstration taught, waiting for the agent's next step.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Taught {
    opponent: usize,
    state: Vec<f64>,
    action: Action,
}

/// The `rate` score keeps its confidences in thousandths of a point, so that a step of
/// 1/RATE_WINDOW of the way is not lost to rounding; they are shown in points like the others.
const RATE_SCALE: i32 = 1000;

/// One step of the `rate` score (in thousandths): 1/RATE_WINDOW of the way from `c` to
/// `target` (integers, so every build and host computes the same).
fn rate_step(c: i32, target: i32) -> i32 {
    // in i64: a large conf_limit times RATE_SCALE may not fit twice in an i32
    let (c, t) = (c as i64, target as i64);
    (c + (t - c) / crate::scenario::RATE_WINDOW as i64) as i32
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
    pub counters: PredictionCounters,
}

impl Predictor {
    /// Its state for a checkpoint.
    pub fn state(&self) -> PredictorState {
        PredictorState {
            conf: self.conf.clone(),
            eps_model: self.eps_model,
            events: self.events,
            rng: self.rng.clone(),
            pending: self.pending.clone(),
            now: self.now,
            counters: self.counters,
            model_moves: self.model_moves.clone(),
            online: self.online.clone(),
            taught: self.taught.clone(),
        }
    }

    /// Go on from a checkpoint's state; refused when it holds another number of models.
    pub fn set_state(&mut self, s: PredictorState) -> Result<(), String> {
        if s.conf.len() != self.conf.len()
            || s.model_moves.len() != self.conf.len()
            || s.pending.iter().any(|p| p.model >= self.conf.len())
            || s.online.is_some() != self.online.is_some()
        {
            let online = |o: bool| if o { " (online included)" } else { "" };
            return Err(format!(
                "checkpoint has {} model confidences{}, this navigator {} models{}",
                s.conf.len(),
                online(s.online.is_some()),
                self.conf.len(),
                online(self.online.is_some()),
            ));
        }
        self.conf = s.conf;
        self.eps_model = s.eps_model;
        self.events = s.events;
        self.rng = s.rng;
        self.pending = s.pending;
        self.now = s.now;
        // MT too: the run's training time is the first measurement, not the retraining's
        self.counters = s.counters;
        self.model_moves = s.model_moves;
        self.online = s.online;
        self.taught = s.taught;
        Ok(())
    }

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
            counters: PredictionCounters {
                train,
                ..PredictionCounters::default()
            },
        }
    }

    /// The models' confidences in points, within ±conf_limit.
    pub fn confidences(&self) -> Vec<i32> {
        match self.score {
            PredictionScore::Rate => self.conf.iter().map(|c| c / RATE_SCALE).collect(),
            _ => self.conf.clone(),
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
        if let Some(online) = self.online.as_mut() {
            // the moves demonstrations taught since the last step, in the order they came
            // (a student gets one demonstration per step)
            for t in std::mem::take(&mut self.taught) {
                online.learn(t.opponent, &t.state, t.action, true);
            }
            let first = first_predator(snap);
            for m in &moves {
                let o = m.body - first;
                let hit = online.predict(o, &m.view.state, m.view.valid) == Some(m.action);
                self.counters.online_checked += 1;
                self.counters.online_hits += hit as u64;
                online.track(o, hit);
                // a prediction is asked for when a navigator is within the radius and moves
                // one cell: the predator's view then has a navigator within radius + 1
                let near = m.nearest_navigator.is_some_and(|d| d <= self.radius + 1);
                online.learn(o, &m.view.state, m.action, near);
            }
        }
        self.last = Some(((mission, step), snap.clone()));
        for _ in 0..self.events {
            self.eps_model = self.schedule.next(self.eps_model);
        }
        self.events = 0;
    }

    /// Score prediction `p` on `snap`, the snapshot after its step, with `moves` the predators'
    /// moves into it: by the confidence score, and by the exact move.
    fn score(&mut self, p: &Pending, snap: &Snapshot, moves: &[ObservedMove]) {
        let moved_as_predicted = snap
            .bodies
            .get(p.subject)
            .is_some_and(|b| b.cell == p.destination);
        // each predicted predator with the move it made, where that move is known
        let checked: Vec<(&Predicted, Action)> = p
            .predicted
            .iter()
            .filter(|_| moved_as_predicted)
            .filter_map(|q| Some((q, moves.iter().find(|m| m.body == q.body)?.action)))
            .collect();
        let outcomes: Vec<bool> = match self.score {
            PredictionScore::Cell => p
                .predicted
                .iter()
                .map(|q| snap.bodies.get(q.body).is_some_and(|b| b.cell == q.cell))
                .collect(),
            PredictionScore::Survival => vec![snap
                .bodies
                .get(p.subject)
                .is_some_and(|b| b.ended != Some(Outcome::Captured))],
            PredictionScore::Move | PredictionScore::Rate => {
                checked.iter().map(|(q, a)| q.action == Some(*a)).collect()
            }
        };
        for ok in outcomes {
            let c = &mut self.conf[p.model];
            *c = match self.score {
                PredictionScore::Rate => {
                    let target = self.limit.saturating_mul(RATE_SCALE);
                    rate_step(*c, if ok { target } else { -target })
                }
                _ => (*c + if ok { 1 } else { -1 }).clamp(-self.limit, self.limit),
            };
            if ok {
                self.counters.hits += 1;
            } else {
                self.counters.misses += 1;
            }
        }
        for (q, a) in checked {
            let hit = q.action == Some(a);
            self.model_moves[p.model].0 += 1;
            self.model_moves[p.model].1 += hit as u64;
            if let Some(pa) = q.action {
                self.counters.confusion[pa.index()][a.index()] += 1;
            }
            if let Some(part) = q.part {
                let k = part as usize;
                self.counters.online_parts[k].0 += 1;
                self.counters.online_parts[k].1 += hit as u64;
            }
        }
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

    /// A teacher's demonstration of `demo` for body `subject` of `snap` came with its model's
    /// predicted moves of the detected predators (`teach_models`): the online model learns
    /// each on the predator's view after the demonstrated move, as if observed, at this
    /// agent's next step — so that what it answers its own students within this step never
    /// depends on when the demonstration came. A body that is not a predator, or a move its
    /// view does not allow, is refused and counted.
    pub fn learn_taught(
        &mut self,
        snap: &Snapshot,
        subject: usize,
        demo: Action,
        moves: &[(u32, u8)],
    ) {
        if self.online.is_none() || subject >= snap.bodies.len() {
            return;
        }
        let first = first_predator(snap);
        let moved = snap.with_move(subject, demo);
        for &(body, a) in moves {
            let body = body as usize;
            let ok = snap
                .bodies
                .get(body)
                .is_some_and(|b| b.role == Role::Predator);
            let view = ok.then(|| moved.phase_view(body, &self.layout));
            match (view, Action::new(a)) {
                (Some(v), Some(a)) if v.valid.contains(a) => {
                    self.taught.push(Taught {
                        opponent: body - first,
                        state: v.state,
                        action: a,
                    });
                    self.counters.taught_moves += 1;
                }
                _ => self.counters.taught_refused += 1,
            }
        }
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
                predicted[a.index()].push(Predicted {
                    body: o,
                    action,
                    cell: q,
                    part,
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
mod tests {
    use super::*;
    use memas_world::{Body, Field, Heading};

    /// Always predicts one fixed action.
    struct Fixed(Action);
    impl OpponentModel for Fixed {
        fn name(&self) -> &str {
            "fixed"
        }
        fn predict(&self, _: usize, _: &[f64], valid: ActionSet) -> Option<Action> {
            valid.contains(self.0).then_some(self.0).or(valid.nth(0))
        }
        fn codes(&self) -> usize {
            0
        }
    }

    fn field() -> Field {
        Field {
            width: 8,
            height: 8,
            mines: vec![false; 64],
            flag: Cell::new(7, 7),
        }
    }

    /// A navigator at (3,3) facing north, a predator at (3,1) facing south.
    fn snap() -> Snapshot {
        Snapshot {
            field: field(),
            bodies: vec![
                Body {
                    role: Role::Navigator,
                    cell: Cell::new(3, 3),
                    heading: Heading::new(0),
                    ended: None,
                },
                Body {
                    role: Role::Predator,
                    cell: Cell::new(3, 1),
                    heading: Heading::new(4),
                    ended: None,
                },
            ],
        }
    }

    fn spec() -> PredictionSpec {
        PredictionSpec {
            enabled: true,
            ..PredictionSpec::default()
        }
    }

    /// Agent `index`'s predictor (seed 1) with one candidate: "the predator steps FRONT".
    fn front_predictor(index: usize, spec: &PredictionSpec) -> Predictor {
        Predictor::new(
            index,
            1,
            spec,
            vec![Box::new(Fixed(Action::FRONT))],
            Duration::ZERO,
        )
    }

    #[test]
    fn the_move_into_the_predicted_cell_is_discarded() {
        let mut p = front_predictor(0, &spec());
        let s = snap();
        let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
        // the predator steps south to (3,2): moving front (north) to (3,2) is caught
        let front = Action::FRONT;
        assert!(!f.allowed.contains(front), "{:?}", f.allowed);
        assert_eq!(f.allowed.len(), 4);
        assert_eq!(p.counters.predictions, 1);
        assert_eq!(p.counters.discarded, 1);
    }

    /// `s` after the navigator's `nav` move and predator body 1's `pred` move.
    fn after(s: &Snapshot, nav: Action, pred: Action) -> Snapshot {
        s.with_move(0, nav).with_move(1, pred)
    }

    #[test]
    fn exact_move_accuracy_counts_the_predicted_move_whatever_the_score() {
        let mut p = front_predictor(0, &spec());
        let s = snap();
        p.begin_step(&s, 0, 0);
        let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
        p.commit(f, Asker::Own, Action::LEFT);
        // the predator stepped front, as predicted
        let s1 = after(&s, Action::LEFT, Action::FRONT);
        p.begin_step(&s1, 0, 1);
        assert_eq!(p.moves(), (1, 1));
        assert_eq!(p.counters.confusion[2][2], 1);
        assert_eq!(p.counters.observed_moves, 1);
        // next it turns left: the survival score is a hit, the move a miss
        let f = p.filter(&s1, 0, ActionSet::ALL, Asker::Own).unwrap();
        p.commit(f, Asker::Own, Action::RIGHT);
        let s2 = after(&s1, Action::RIGHT, Action::LEFT);
        p.begin_step(&s2, 0, 2);
        assert_eq!((p.counters.hits, p.counters.misses), (2, 0));
        assert_eq!(p.moves(), (2, 1));
        assert_eq!(p.counters.confusion[2][0], 1);
        assert_eq!(p.model_moves(), &[(2, 1)]);
        // a snapshot of another mission: nothing observed, nothing checked
        let f = p.filter(&s2, 0, ActionSet::ALL, Asker::Own).unwrap();
        p.commit(f, Asker::Own, Action::RIGHT);
        p.begin_step(&s, 1, 0);
        assert_eq!(p.counters.observed_moves, 2);
        assert_eq!(p.moves().0, 2);
    }

    /// A student may vary its teacher's demonstration: the teacher's prediction, made for
    /// the demonstrated move, is not checked against a predator that answered another move.
    #[test]
    fn a_prediction_for_a_move_the_subject_did_not_make_is_not_checked() {
        let mut p = front_predictor(1, &spec());
        let s = snap();
        p.begin_step(&s, 0, 0);
        let asker = Asker::Student {
            index: 0,
            mission: 0,
            step: 0,
        };
        let f = p.filter(&s, 0, ActionSet::ALL, asker).unwrap();
        p.commit(f, asker, Action::LEFT);
        // the student went right instead
        p.begin_step(&after(&s, Action::RIGHT, Action::FRONT), 0, 1);
        assert_eq!(p.moves().0, 0);
        assert_eq!(p.counters.observed_moves, 1);
    }

    #[test]
    fn the_online_model_learns_each_observed_move_after_predicting_it() {
        let spec = PredictionSpec {
            online: true,
            ..spec()
        };
        let mut p = Predictor::new(0, 1, &spec, Vec::new(), Duration::ZERO);
        assert_eq!(p.model_names(), vec!["online"]);
        let s = snap();
        p.begin_step(&s, 0, 0);
        let s1 = after(&s, Action::LEFT, Action::RIGHT_FRONT);
        p.begin_step(&s1, 0, 1);
        // it knew nothing before the first move
        assert_eq!((p.counters.online_checked, p.counters.online_hits), (1, 0));
        assert_eq!(p.online().unwrap().counters.updates, 1);
        // the predator's view at that step, asked again, gets the move it made
        let view = s
            .with_move(0, Action::LEFT)
            .phase_view(1, &StateLayout::adapted());
        assert_eq!(
            p.model(0).predict(0, &view.state, view.valid),
            Some(Action::RIGHT_FRONT)
        );
        // and a prediction with it is the online model's
        let f = p.filter(&s1, 0, ActionSet::ALL, Asker::Own);
        assert!(f.is_some_and(|f| f.model == 0));
    }

    #[test]
    fn no_opponent_in_radius_means_no_prediction() {
        let mut p = front_predictor(0, &spec());
        let mut s = snap();
        s.bodies[1].cell = Cell::new(3, 0); // distance 3
        assert!(p.filter(&s, 0, ActionSet::ALL, Asker::Own).is_none());
        assert_eq!(p.counters.predictions, 0);
    }

    #[test]
    fn when_every_move_fails_all_valid_moves_stay() {
        // a model that always predicts the navigator's destination is impossible to dodge
        // with only one valid action into the predator's path
        let mut p = front_predictor(0, &spec());
        let s = snap();
        let only_front = ActionSet::from_bits(1 << Action::FRONT.index());
        let f = p.filter(&s, 0, only_front, Asker::Own).unwrap();
        assert_eq!(f.allowed, only_front);
    }

    #[test]
    fn confidence_follows_the_outcome_and_is_clamped() {
        let spec = PredictionSpec {
            conf_limit: 2,
            score: PredictionScore::Cell,
            ..spec()
        };
        let mut p = front_predictor(0, &spec);
        let s = snap();
        for k in 0..4 {
            let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
            p.commit(f, Asker::Own, Action::LEFT);
            // the predator did step south as predicted
            let mut next = s.clone();
            next.bodies[1].cell = Cell::new(3, 2);
            p.begin_step(&next, 0, k as u32 + 1);
            assert_eq!(p.confidences()[0], (k + 1).min(2));
        }
        let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
        p.commit(f, Asker::Own, Action::LEFT);
        p.begin_step(&s, 0, 5); // it stayed: a miss
        assert_eq!(p.confidences()[0], 1);
        assert_eq!((p.counters.hits, p.counters.misses), (4, 1));
    }

    /// The default score: +1 when the navigator was not caught at the next step, whatever cell
    /// the predator went to; −1 when it was.
    #[test]
    fn the_survival_score_follows_the_navigators_fate_not_the_predicted_cell() {
        assert_eq!(spec().score, PredictionScore::Survival);
        let mut p = front_predictor(0, &spec());
        let s = snap();
        let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
        p.commit(f, Asker::Own, Action::LEFT);
        p.begin_step(&s, 0, 1); // the predator stayed (a wrong cell), the navigator lives
        assert_eq!(p.confidences()[0], 1);
        let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
        p.commit(f, Asker::Own, Action::LEFT);
        let mut caught = s.clone();
        caught.bodies[0].ended = Some(Outcome::Captured);
        p.begin_step(&caught, 0, 2);
        assert_eq!(p.confidences()[0], 0);
        assert_eq!((p.counters.hits, p.counters.misses), (1, 1));
    }

    /// The `move` score: +1 when the predator made the predicted move, −1 when it made
    /// another, nothing when the move cannot be checked (the navigator went elsewhere).
    #[test]
    fn the_move_score_follows_the_predators_move_and_skips_what_cannot_be_checked() {
        let spec = PredictionSpec {
            score: PredictionScore::Move,
            ..spec()
        };
        let mut p = front_predictor(0, &spec);
        let s = snap();
        p.begin_step(&s, 0, 0);
        let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
        p.commit(f, Asker::Own, Action::LEFT);
        let s1 = after(&s, Action::LEFT, Action::FRONT); // as predicted
        p.begin_step(&s1, 0, 1);
        assert_eq!(p.confidences()[0], 1);
        let f = p.filter(&s1, 0, ActionSet::ALL, Asker::Own).unwrap();
        p.commit(f, Asker::Own, Action::RIGHT);
        // the predator turned left: the navigator lives (survival would score +1), a miss here
        let s2 = after(&s1, Action::RIGHT, Action::LEFT);
        p.begin_step(&s2, 0, 2);
        assert_eq!(p.confidences()[0], 0);
        assert_eq!((p.counters.hits, p.counters.misses), (1, 1));
        // predicted for a move the navigator did not make: not scored
        let f = p.filter(&s2, 0, ActionSet::ALL, Asker::Own).unwrap();
        p.commit(f, Asker::Own, Action::RIGHT);
        p.begin_step(&after(&s2, Action::LEFT, Action::FRONT), 0, 3);
        assert_eq!(p.confidences()[0], 0);
        assert_eq!((p.counters.hits, p.counters.misses), (1, 1));
    }

    /// The `rate` score settles where the hit rate puts it, also below half: a model right a
    /// fifth of the time ranks above one right a tenth (under `move` both sink to the floor).
    #[test]
    fn the_rate_score_ranks_models_by_their_hit_rate_even_below_half() {
        let lim = 100 * super::RATE_SCALE;
        let settle = |hits_in_10: usize| {
            let mut c = 0;
            let mut sum = 0i64;
            for k in 0..4000 {
                let target = if k % 10 < hits_in_10 { lim } else { -lim };
                c = super::rate_step(c, target);
                if k >= 2000 {
                    sum += c as i64;
                }
            }
            (sum / 2000) as i32 / super::RATE_SCALE
        };
        // near 100·(2·rate − 1): −80, −60, +20
        let (a, b, h) = (settle(1), settle(2), settle(6));
        assert!((-84..=-76).contains(&a), "{a}");
        assert!((-64..=-56).contains(&b), "{b}");
        assert!((16..=24).contains(&h), "{h}");
        // it stays within the limit on a run of hits
        let mut c = -lim;
        for _ in 0..2000 {
            c = super::rate_step(c, lim);
        }
        assert!(c <= lim && c > lim - super::RATE_SCALE, "{c}");
    }

    #[test]
    fn predictions_older_than_the_previous_step_are_dropped_unscored() {
        let mut p = front_predictor(1, &spec());
        let s = snap();
        p.begin_step(&s, 0, 3);
        // served while this teacher's own mission was over: step 7 of mission 0
        let asker = Asker::Student {
            index: 0,
            mission: 0,
            step: 7,
        };
        let f = p.filter(&s, 0, ActionSet::ALL, asker).unwrap();
        p.commit(f, asker, Action::LEFT);
        p.begin_step(&s, 1, 0);
        assert_eq!((p.counters.hits, p.counters.misses), (0, 0));
        assert_eq!(p.confidences()[0], 0);
    }

    #[test]
    fn eps_model_decays_per_prediction_at_the_next_step() {
        let mut p = Predictor::new(
            0,
            1,
            &spec(),
            vec![
                Box::new(Fixed(Action::FRONT)),
                Box::new(Fixed(Action::LEFT)),
            ],
            Duration::ZERO,
        );
        let s = snap();
        for _ in 0..3 {
            p.filter(&s, 0, ActionSet::ALL, Asker::Own);
        }
        assert_eq!(p.eps_model(), 1.0, "frozen within the step");
        p.begin_step(&s, 0, 1);
        assert!((p.eps_model() - (1.0 - 3.0 * 0.0005)).abs() < 1e-12);
    }

    #[test]
    fn a_students_request_gets_the_same_model_whatever_else_happened_in_the_step() {
        let models = || -> Vec<Box<dyn OpponentModel>> {
            vec![
                Box::new(Fixed(Action::FRONT)),
                Box::new(Fixed(Action::LEFT)),
                Box::new(Fixed(Action::RIGHT)),
            ]
        };
        let s = snap();
        let ask = |p: &mut Predictor, student| {
            p.filter(
                &s,
                0,
                ActionSet::ALL,
                Asker::Student {
                    index: student,
                    mission: 4,
                    step: 2,
                },
            )
            .unwrap()
            .model
        };
        let mut a = Predictor::new(2, 9, &spec(), models(), Duration::ZERO);
        let mut b = Predictor::new(2, 9, &spec(), models(), Duration::ZERO);
        let a0 = ask(&mut a, 0);
        let a1 = ask(&mut a, 1);
        let b1 = ask(&mut b, 1);
        let b0 = ask(&mut b, 0);
        assert_eq!((a0, a1), (b0, b1));
    }

    /// A teacher whose own mission ended observes no more steps of it: its predictions for a
    /// student are scored at its next step on the outcome the student sent, in the same
    /// canonical order whatever order the outcomes came in — or dropped with `after_end =
    /// "drop"`, as before.
    #[test]
    fn a_finished_teachers_predictions_are_scored_on_the_students_outcome() {
        let s = snap();
        let teach = |after_end: AfterEnd, outcome_first: bool| {
            let spec = PredictionSpec {
                after_end,
                ..spec()
            };
            let mut p = front_predictor(1, &spec);
            // the teacher's own mission ended at step 0 of mission 0
            p.begin_step(&s, 0, 0);
            let mut s_now = s.clone();
            let mut next = Vec::new();
            for step in 0..2u32 {
                let asker = Asker::Student {
                    index: 0,
                    mission: 0,
                    step,
                };
                let f = p.filter(&s_now, 0, ActionSet::ALL, asker).unwrap();
                // the student goes left; the predator steps front (as predicted), then left
                p.commit(f, asker, Action::LEFT);
                let pred = if step == 0 {
                    Action::FRONT
                } else {
                    Action::LEFT
                };
                let s_next = after(&s_now, Action::LEFT, pred);
                next.push((step + 1, s_next.clone()));
                s_now = s_next;
            }
            if !outcome_first {
                next.reverse();
            }
            for (step, snap) in &next {
                p.student_outcome(0, 0, *step, snap);
            }
            // nothing is scored before the teacher's next step
            assert_eq!(p.moves(), (0, 0));
            p.begin_step(&s, 1, 0);
            (p.moves(), p.counters.hits, p.confidences())
        };
        assert_eq!(teach(AfterEnd::Score, true), ((2, 1), 2, vec![2]));
        assert_eq!(teach(AfterEnd::Score, false), teach(AfterEnd::Score, true));
        assert_eq!(teach(AfterEnd::Drop, true), ((0, 0), 0, vec![0]));
    }

    /// While the teacher still observes the mission, its own snapshot scores its predictions
    /// for the student; an outcome the student sends changes nothing.
    #[test]
    fn a_teacher_still_in_its_mission_scores_on_its_own_snapshot() {
        let s = snap();
        let asker = Asker::Student {
            index: 0,
            mission: 0,
            step: 0,
        };
        let run = |outcome: Option<&Snapshot>| {
            let mut p = front_predictor(1, &spec());
            p.begin_step(&s, 0, 0);
            let f = p.filter(&s, 0, ActionSet::ALL, asker).unwrap();
            p.commit(f, asker, Action::LEFT);
            if let Some(o) = outcome {
                p.student_outcome(0, 0, 1, o);
            }
            p.begin_step(&after(&s, Action::LEFT, Action::FRONT), 0, 1);
            (p.moves(), p.counters.hits)
        };
        // a forged outcome (the predator turned left instead) is not used
        let other = after(&s, Action::LEFT, Action::LEFT);
        assert_eq!(run(None), ((1, 1), 1));
        assert_eq!(run(Some(&other)), run(None));
    }

    #[test]
    fn a_greedy_teacher_predicts_for_students_with_its_most_confident_model() {
        let models = || -> Vec<Box<dyn OpponentModel>> {
            vec![
                Box::new(Fixed(Action::FRONT)),
                Box::new(Fixed(Action::LEFT)),
            ]
        };
        let s = snap();
        let chosen = |choice: TeacherChoice| {
            let spec = PredictionSpec {
                teacher_choice: choice,
                ..spec()
            };
            let mut p = Predictor::new(2, 9, &spec, models(), Duration::ZERO);
            p.conf = vec![0, 5];
            (0..40)
                .map(|step| {
                    let asker = Asker::Student {
                        index: 0,
                        mission: 0,
                        step,
                    };
                    p.filter(&s, 0, ActionSet::ALL, asker).unwrap().model
                })
                .collect::<Vec<_>>()
        };
        // eps_model is 1 at the start: exploring, the teacher picks both models
        assert!(chosen(TeacherChoice::Explore).contains(&0));
        assert!(chosen(TeacherChoice::Greedy).iter().all(|&m| m == 1));
    }

    /// With `teach_models` a demonstration's predicted moves teach the student's online
    /// model, on the predator's view after the demonstrated move; what is not a predator's
    /// valid move is refused.
    #[test]
    fn a_demonstrations_predicted_moves_teach_the_students_online_model() {
        let spec = PredictionSpec {
            online: true,
            models: vec![],
            ..spec()
        };
        let mut p = Predictor::new(0, 1, &spec, Vec::new(), Duration::ZERO);
        let s = snap();
        let view = s
            .with_move(0, Action::LEFT)
            .phase_view(1, &StateLayout::adapted());
        let online = |p: &Predictor| p.online().unwrap().predict(0, &view.state, view.valid);
        assert_eq!(online(&p), None, "nothing learnt yet");
        let front = Action::FRONT.index() as u8;
        p.learn_taught(
            &s,
            0,
            Action::LEFT,
            &[(1, front), (0, front), (1, 9), (7, front)],
        );
        assert_eq!((p.counters.taught_moves, p.counters.taught_refused), (1, 3));
        // learnt at the agent's next step, not when the demonstration came
        assert_eq!(online(&p), None, "nothing learnt within the step");
        p.begin_step(&s, 1, 0);
        assert_eq!(online(&p), Some(Action::FRONT));
    }
}

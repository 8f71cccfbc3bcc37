//! The world's process loop: the lockstep coordinator of DESIGN.md "Process model and
//! protocol", as a [`memas_bus::Node`] that any transport can carry. This is the one module of
//! the crate that imports the bus; it converts between the rules' types and the messages.
//!
//! Sequence per run: every agent's hello (the start barrier: each agent says hello only after
//! all its subscriptions exist) → per mission: per step, the navigators' phase then the
//! predators' phase (observations out, every active agent's action in, moves applied) → the
//! closing observations → every agent's report (fitness advert) → the next mission. At the
//! end, a shutdown to every agent.

use std::time::Duration;

use memas_bus::admit::{Admission, Limits};
use memas_bus::codec::Header;
use memas_bus::messages::{self, Control, Kind, WORLD};
use memas_bus::{Node, Outbox, Topic};

use crate::digest::RunDigest;
use crate::geom::Action;
use crate::mission::{outcome_shares, Mission, NavigatorResult, Observation, Phase, TaskConfig};
use crate::rng::{stream, StreamRng};
use crate::scenario::WorldScenario;
use crate::snapshot::Snapshot;

mod account;
mod checkpoint;
mod convert;
mod main;
mod waits;

pub use account::{Progress, WorldResult};
use waits::State;

pub use checkpoint::{
    WorldCheckpoint, DIGEST_LOG, RESULTS_LOG, WORLD_CKPT_TAG, WORLD_CKPT_VERSION,
};
#[cfg(test)]
mod tests;

use convert::transition_code;
pub use convert::{
    agent_label, frame, observation_from_msg, percentiles, snapshot_from_msg, snapshot_to_msg,
};
pub use main::{load_scenario, main};

/// The world process's node.
pub struct WorldNode {
    sc: WorldScenario,
    task: TaskConfig,
    run_id: u64,
    rng: StreamRng,
    state: State,
    mission_index: u64,
    mission: Option<Mission>,
    awaiting: Vec<bool>,
    acts: Vec<(usize, Action)>,
    reports: Vec<Option<messages::Report>>,
    byes: Vec<bool>,
    drain_ticks: u64,
    last_reports: Vec<Option<messages::Report>>,
    hello: Vec<Option<u32>>,
    /// Per agent, the largest sign of life of an agent still setting up (Hello::setting_up).
    beats: Vec<u64>,
    /// Per navigator, the rounds of navigator observations since its last observation (PTL).
    rounds_since: Vec<Vec<messages::Round>>,
    digest: RunDigest,
    /// The digest and results logs beside the checkpoints, as far as they are written.
    logs: checkpoint::Logs,
    results: Vec<Vec<NavigatorResult>>,
    moves: Vec<Vec<(u64, u64)>>,
    /// The one admission layer (memas_bus::admit): what the world takes and what it dropped.
    admission: Admission,
    refused: u64,
    on_progress: Option<Box<dyn FnMut(Progress) + Send>>,
    on_step: Option<StepHook>,
    /// Start of the current step and the durations so far (only with `measure_steps`).
    step_clock: Option<(std::time::Instant, Vec<f32>)>,
    /// When the first mission began and the last one ended (never part of a result's digest).
    loop_clock: (Option<std::time::Instant>, Option<std::time::Instant>),
    /// Seconds of the step loop before the checkpoint this run was restored from.
    loop_before: f64,
    agent_steps: u64,
    /// Where and how often to checkpoint, and the mission restored from (not written again).
    checkpoints: Option<memas_bus::files::CheckpointPlan>,
    restored_at: Option<u64>,
    fatal: Option<String>,
    /// When the world last took a frame it was waiting for (a hello, an action, a report):
    /// the deadline runs from there, so frames it drops — a flood of them, replays — never
    /// hide an agent that has stopped answering (issue 16).
    progressed: memas_bus::awake::AwakeInstant,
}

/// Longest wait for the agents' byes after the shutdown: a lost bye must not fail a finished
/// run.
pub const DRAIN: Duration = Duration::from_secs(3);

/// Sees the field of every mission at its start and after every step, with the actions the
/// step applied to each body (none at the start): `memas render`, the Python package's record
/// of a run.
pub type StepHook = Box<dyn FnMut(u64, &Snapshot, &[Option<Action>]) + Send>;

impl WorldNode {
    pub fn new(sc: WorldScenario, run_id: u64) -> WorldNode {
        let task = sc.task();
        let n = task.agents();
        WorldNode {
            rng: stream(sc.seed, "world", 0, &sc.field.stream),
            task,
            run_id,
            state: State::Hello,
            mission_index: 0,
            mission: None,
            awaiting: vec![false; n],
            acts: Vec::new(),
            reports: vec![None; n],
            byes: vec![false; n],
            drain_ticks: 0,
            last_reports: vec![None; n],
            rounds_since: vec![Vec::new(); sc.navigators],
            hello: vec![None; n],
            beats: vec![0; n],
            digest: RunDigest::new(),
            logs: checkpoint::Logs::default(),
            results: Vec::new(),
            moves: Vec::new(),
            admission: Admission::new(
                run_id,
                Limits {
                    agents: n,
                    navigators: sc.navigators,
                    // the world receives no observations, requests or tuples
                    obs_state: 0,
                    navigator_state: 0,
                },
            ),
            refused: 0,
            on_progress: None,
            on_step: None,
            step_clock: sc
                .runtime
                .measure_steps
                .then(|| (std::time::Instant::now(), Vec::new())),
            loop_clock: (None, None),
            loop_before: 0.0,
            agent_steps: 0,
            checkpoints: None,
            restored_at: None,
            fatal: None,
            progressed: memas_bus::awake::AwakeInstant::now(),
            sc,
        }
    }

    /// Called with (mission, snapshot) when a mission starts and after each of its steps.
    pub fn on_step(mut self, f: StepHook) -> Self {
        self.on_step = Some(f);
        self
    }

    /// Called at each mission end (the binary prints it for the launcher).
    pub fn on_progress(mut self, f: impl FnMut(Progress) + Send + 'static) -> Self {
        self.on_progress = Some(Box::new(f));
        self
    }

    fn n(&self) -> usize {
        self.task.agents()
    }

    fn label(&self, i: usize) -> String {
        agent_label(self.sc.navigators, i)
    }

    fn header(&self, kind: Kind, step: u32) -> Header {
        Header::new(self.run_id, WORLD, kind as u16, self.mission_index, step)
    }

    fn reject(&mut self, topic: Topic, why: &str) {
        self.admission.reject(topic, why);
    }

    fn send_obs(&mut self, obs: Observation, out: &mut Outbox) {
        let prev = if obs.agent < self.sc.navigators {
            std::mem::take(&mut self.rounds_since[obs.agent])
        } else {
            Vec::new()
        };
        let m = self.mission.as_ref().expect("mission running");
        let body = messages::Obs {
            active: obs.active,
            reward: obs.reward,
            transition: transition_code(obs.transition),
            outcome: obs.outcome.map_or(0, |o| o.code()),
            state: obs.state,
            valid: obs.valid.bits(),
            prev_rounds: prev,
            snapshot: self
                .sc
                .snapshot_for(obs.agent)
                .then(|| snapshot_to_msg(m.snapshot())),
        };
        let i = obs.agent;
        out.send(
            Topic::Obs(i as u32),
            frame(self.header(Kind::Obs, obs.step), &body),
        );
    }

    /// The round of navigator observations `obs` forms (none for a predator phase).
    fn navigator_round(&self, phase: Phase, obs: &[Observation]) -> Option<messages::Round> {
        let navs: Vec<u32> = obs
            .iter()
            .filter(|o| o.agent < self.sc.navigators)
            .map(|o| o.agent as u32)
            .collect();
        (phase == Phase::Navigators && !navs.is_empty()).then(|| messages::Round {
            mission: self.mission_index,
            step: obs[0].step,
            navigators: navs,
        })
    }

    /// Announce `round` with every navigator's next observation.
    fn push_round(&mut self, round: Option<messages::Round>) {
        if let Some(r) = round {
            for l in &mut self.rounds_since {
                l.push(r.clone());
            }
        }
    }

    fn begin_mission(&mut self, out: &mut Outbox) {
        self.checkpoint();
        self.loop_clock
            .0
            .get_or_insert_with(std::time::Instant::now);
        let m = Mission::new(&self.task, &mut self.rng);
        if let Some(f) = self.on_step.as_mut() {
            f(self.mission_index, m.snapshot(), &[]);
        }
        self.mission = Some(m);
        self.reports = vec![None; self.n()];
        self.run_phase(Phase::Navigators, out);
    }

    fn run_phase(&mut self, phase: Phase, out: &mut Outbox) {
        self.state = State::Phase(phase);
        if phase == Phase::Navigators {
            if let Some((t, _)) = self.step_clock.as_mut() {
                *t = std::time::Instant::now();
            }
        }
        let m = self.mission.as_mut().expect("mission running");
        let ids = m.begin_phase(phase);
        let obs: Vec<Observation> = ids.into_iter().map(|i| m.observe(i)).collect();
        let round = self.navigator_round(phase, &obs);
        for o in obs {
            self.awaiting[o.agent] = o.active;
            self.send_obs(o, out);
        }
        self.push_round(round);
        if !self.awaiting.iter().any(|a| *a) {
            self.finish_phase(phase, out);
        }
    }

    fn finish_phase(&mut self, phase: Phase, out: &mut Outbox) {
        let acts = std::mem::take(&mut self.acts);
        self.agent_steps += acts.len() as u64;
        let m = self.mission.as_mut().expect("mission running");
        self.refused += m.apply(phase, &acts).len() as u64;
        match phase {
            Phase::Navigators => self.run_phase(Phase::Predators, out),
            Phase::Predators => {
                if let Some((t, v)) = self.step_clock.as_mut() {
                    v.push(t.elapsed().as_secs_f32() * 1e6);
                }
                m.end_step();
                let a = m.take_step_actions();
                if let Some(f) = self.on_step.as_mut() {
                    f(self.mission_index, m.snapshot(), &a);
                }
                self.digest.absorb_step(self.mission_index, m, &a);
                if m.is_over() {
                    let mut closing = Vec::new();
                    m.close(|o| closing.push(o));
                    let round = self.navigator_round(Phase::Navigators, &closing);
                    for o in closing {
                        self.send_obs(o, out);
                    }
                    self.push_round(round);
                    self.state = State::Reports;
                    self.maybe_next_mission(out);
                } else {
                    self.run_phase(Phase::Navigators, out);
                }
            }
        }
    }

    fn maybe_next_mission(&mut self, out: &mut Outbox) {
        if self.state != State::Reports || self.reports.iter().any(|r| r.is_none()) {
            return;
        }
        let m = self.mission.take().expect("mission over");
        self.results.push(m.navigator_results());
        let moves = |r: &Option<messages::Report>| {
            r.as_ref()
                .map_or((0, 0), |r| (r.moves_checked, r.moves_hit))
        };
        let mission_moves = (0..self.sc.navigators)
            .map(|i| {
                let (now, before) = (moves(&self.reports[i]), moves(&self.last_reports[i]));
                (
                    now.0.saturating_sub(before.0),
                    now.1.saturating_sub(before.1),
                )
            })
            .collect();
        self.moves.push(mission_moves);
        self.last_reports = std::mem::take(&mut self.reports);
        self.mission_index += 1;
        let recent_success = 100.0 * self.recent_success();
        let size = self.sc.block as usize;
        let block = self
            .results
            .len()
            .is_multiple_of(size)
            .then(|| outcome_shares(&self.results[self.results.len() - size..]));
        if let Some(b) = &block {
            // once a block: a rate a person can read
            tracing::debug!(
                "mission {}: the last {size} missions' outcomes (%): success {:.1}, collision \
                 {:.1}, captured {:.1}, mine {:.1}, timeout {:.1}; every report in",
                self.mission_index,
                b[0],
                b[1],
                b[2],
                b[3],
                b[4]
            );
        }
        if let Some(f) = self.on_progress.as_mut() {
            f(Progress {
                missions_done: self.mission_index,
                missions: self.sc.missions,
                recent_success,
                block,
            });
        }
        if self.mission_index >= self.sc.missions {
            self.loop_clock.1 = Some(std::time::Instant::now());
            tracing::debug!(
                "mission {}: the last; shutdown sent, waiting for every agent's bye",
                self.mission_index
            );
            out.send(
                Topic::Control,
                frame(self.header(Kind::Control, 0), &Control::Shutdown),
            );
            // wait for every agent's bye (bounded: DRAIN), so that no agent misses the
            // shutdown because this process's services went away first
            self.state = State::Draining;
            self.progressed = memas_bus::awake::AwakeInstant::now();
        } else {
            self.begin_mission(out);
        }
    }

    fn on_act_topic(&mut self, i: usize, bytes: &[u8], out: &mut Outbox) {
        let topic = Topic::Act(i as u32);
        let kinds = [Kind::Hello, Kind::Control, Kind::Act];
        let Some((h, kind)) = self
            .admission
            .header(topic, bytes, &kinds, |s| s as usize == i)
        else {
            return;
        };
        match kind {
            Kind::Hello => {
                let Some(hello) = self.admission.body::<messages::Hello>(topic, bytes) else {
                    return;
                };
                // the barrier's deadline runs from its start and is reset only by what is new:
                // an agent's first hello, or a sign of life of one still setting up with a
                // larger count than its last. A repeated hello, or one replayed by another
                // process, is nothing new (issue 29: they kept a run waiting for ever).
                let now = memas_bus::awake::AwakeInstant::now();
                if hello.setting_up > 0 {
                    if self.state == State::Hello
                        && self.hello[i].is_none()
                        && hello.setting_up > self.beats[i]
                    {
                        self.beats[i] = hello.setting_up;
                        self.progressed = now;
                        tracing::debug!(
                            "{} still setting up: sign of life {}",
                            Self::label(self, i),
                            hello.setting_up
                        );
                    }
                    return;
                }
                if self.hello[i].is_none() {
                    self.hello[i] = Some(hello.pid);
                    tracing::debug!("hello from {} (pid {})", Self::label(self, i), hello.pid);
                    if self.state == State::Hello {
                        self.progressed = now;
                        if self.hello.iter().all(|h| h.is_some()) {
                            tracing::debug!(
                                "start barrier passed: every agent's hello; mission {} begins",
                                self.mission_index
                            );
                            self.begin_mission(out);
                        }
                    }
                }
            }
            Kind::Control => {
                let Some(c) = self.admission.body::<Control>(topic, bytes) else {
                    return;
                };
                if c != Control::Bye {
                    return self.reject(topic, "body");
                }
                // an agent says bye to every shutdown it reads, and the shutdown is repeated:
                // a bye after the last one is no surprise
                if !matches!(self.state, State::Draining | State::Done) {
                    return self.reject(topic, "unexpected");
                }
                if !self.byes[i] {
                    tracing::debug!("bye from {}", Self::label(self, i));
                }
                self.byes[i] = true;
                if self.byes.iter().all(|b| *b) {
                    tracing::debug!("every agent said bye: the run is over");
                    self.state = State::Done;
                }
            }
            _ => {
                let Some(act) = self.admission.body::<messages::Act>(topic, bytes) else {
                    return;
                };
                let State::Phase(phase) = self.state else {
                    return self.reject(topic, "unexpected");
                };
                let step = self.mission.as_ref().map_or(0, |m| m.step());
                if h.mission != self.mission_index || h.step != step {
                    return self.reject(topic, "stale");
                }
                if !self.awaiting[i] {
                    return self.reject(topic, "unexpected");
                }
                let Some(a) = Action::new(act.action) else {
                    return self.reject(topic, "action"); // admission checked it already
                };
                self.awaiting[i] = false;
                self.progressed = memas_bus::awake::AwakeInstant::now();
                self.acts.push((i, a));
                if !self.awaiting.iter().any(|a| *a) {
                    self.finish_phase(phase, out);
                }
            }
        }
    }

    fn on_report(&mut self, bytes: &[u8], out: &mut Outbox) {
        let topic = Topic::Reports;
        let n = self.n();
        let Some((h, r)) =
            self.admission
                .admit::<messages::Report>(topic, Kind::Report, bytes, |s| (s as usize) < n)
        else {
            return;
        };
        let i = h.sender as usize;
        if h.mission != self.mission_index || self.mission.is_none() {
            return self.reject(topic, "stale");
        }
        if self.reports[i].is_some() {
            return self.reject(topic, "duplicate");
        }
        self.reports[i] = Some(r);
        self.progressed = memas_bus::awake::AwakeInstant::now();
        self.maybe_next_mission(out);
    }
}

impl Node for WorldNode {
    fn label(&self) -> String {
        "world".into()
    }

    fn subscriptions(&self) -> Vec<Topic> {
        let mut v: Vec<Topic> = (0..self.n() as u32).map(Topic::Act).collect();
        v.push(Topic::Reports);
        v
    }

    fn publications(&self) -> Vec<Topic> {
        let mut v: Vec<Topic> = (0..self.n() as u32).map(Topic::Obs).collect();
        v.extend([Topic::Control, Topic::WorldStatus]);
        v
    }

    fn start(&mut self, _out: &mut Outbox) {
        // the deadlines run from here, not from the node's construction (a restore, creating
        // every service)
        self.progressed = memas_bus::awake::AwakeInstant::now();
    }

    fn reject_frame(&mut self, topic: Topic, reason: &'static str) {
        self.reject(topic, reason);
    }

    fn on_frame(&mut self, topic: Topic, bytes: &[u8], out: &mut Outbox) {
        match topic {
            Topic::Act(i) if (i as usize) < self.n() => self.on_act_topic(i as usize, bytes, out),
            Topic::Reports => self.on_report(bytes, out),
            t => self.reject(t, "topic"),
        }
    }

    fn on_idle(&mut self, _idle: Duration, out: &mut Outbox) -> Result<(), String> {
        self.check_waits(out)
    }

    fn status(&self) -> Option<(Topic, Vec<u8>)> {
        Some(self.status_frame())
    }

    fn done(&self) -> bool {
        self.state == State::Done
    }
}

//! The agents' process loop: a navigator or predator as a [`memas_bus::Node`]. This is the
//! one module of the crate that imports the bus; it decodes frames, feeds the state machines
//! of `machine`, and serves teacher requests from other agents at any time — a request for
//! (mission m, step t) is answered as soon as this agent has learned from its own step-t
//! observation (or its mission is over), so an answer never depends on timing.

use std::collections::BTreeMap;
use std::time::Duration;

use memas_bus::admit::{Admission, Limits};
use memas_bus::codec::Header;
use memas_bus::messages::{self, Control, Kind, WORLD};
use memas_bus::{Node, Outbox, Topic};
use memas_world::process::{agent_label, frame, observation_from_msg, snapshot_from_msg};
use memas_world::{Action, ActionSet, Observation, Snapshot, StateLayout};

use crate::machine::{Decision, Navigator};
use crate::predator::Predator;
use crate::prediction::{Asker, Predictor};
use crate::scenario::{AgentScenario, Social};
use crate::store;

mod checkpoint;
mod coordinator;
mod run;

use coordinator::{answerable, Coordinator};

pub use checkpoint::{AGENT_CKPT_TAG, AGENT_CKPT_VERSION};
pub use run::{load_scenario, main, run_agent, AgentArgs};

enum Brain {
    Navigator(Box<Navigator>),
    Predator(Predator),
}

/// One agent process's node.
pub struct AgentNode {
    index: usize,
    navigators: usize,
    agents: usize,
    run_id: u64,
    brain: Brain,
    social: Social,
    /// Mission and step of the last observation processed.
    at: Option<(u64, u32)>,
    finished: bool,
    queued: Vec<(Header, messages::DemoRequest)>,
    /// Each student's last answered request (mission, step): an older one is a replay.
    answered: BTreeMap<u32, (u64, u32)>,
    /// When this student asked the teacher it awaits (its index), and how long it waits: the
    /// world's deadline. It asked before the other navigators' actions reached the world, so
    /// its wait ends first and its error names the teacher, not the student blocked behind it
    /// (issue 16); a slow teacher gets the tolerance the world gives any agent.
    asked: Option<(memas_bus::awake::AwakeInstant, u32)>,
    /// When the waiting observation arrived: it waits at most the deadline for the others'
    /// reports and tuples, then fails naming whose are missing.
    waiting_since: memas_bus::awake::AwakeInstant,
    deadline_s: f64,
    awaiting: Option<(u64, Header)>,
    next_corr: u64,
    /// The (mission, step) this navigator last asked a teacher for (its report then carries
    /// its last snapshot when the teacher demonstrated its last move).
    last_asked: Option<(u64, u32)>,
    /// The one admission layer (memas_bus::admit): what this agent takes and what it dropped
    /// (`sim/agent/0/obs: stale`).
    admission: Admission,
    shutdown: bool,
    idle_ticks: u64,
    /// An observation waiting for what must come first: the other navigators' reports of the
    /// previous mission (at a mission start), and their PTL tuples of the previous round.
    waiting: Option<(Header, messages::Obs)>,
    /// The other agents' reports and tuples, and the gates on them (coordinator.rs).
    coord: Coordinator,
    /// The snapshot of the observation being decided (behaviour prediction).
    snapshot: Option<messages::SnapshotMsg>,
    seed: u64,
    /// Where the predator's files go at shutdown (checkpoint folder, recording folder).
    predator_files: (String, String),
    /// A failure that must end this process with an error (e.g. a file it could not write).
    fatal: Option<String>,
    saved: bool,
    /// Where and how often to checkpoint, and the mission restored from (not written again).
    checkpoints: Option<memas_bus::files::CheckpointPlan>,
    restored_at: Option<u64>,
    /// An observation has come since this process started: the world has its hello (until
    /// then the hello is repeated; a restored agent has an `at` but no observation yet).
    greeted: bool,
}

/// The hello of agent `index` (global) of run `run_id`: ready (`setting_up` 0), or the k-th
/// sign of life of an agent still setting up ([`messages::Hello`]).
pub fn hello_frame(run_id: u64, index: usize, navigator: bool, setting_up: u64) -> Vec<u8> {
    let body = messages::Hello {
        role: (!navigator) as u8,
        pid: std::process::id(),
        setting_up,
    };
    frame(
        Header::new(run_id, index as u32, Kind::Hello as u16, 0, 0),
        &body,
    )
}

/// The exact-move accuracy fields of a navigator's report.
fn accuracy_report(p: &Predictor) -> messages::Report {
    let c = &p.counters;
    messages::Report {
        moves_checked: p.moves().0,
        moves_hit: p.moves().1,
        model_moves_checked: p.model_moves().iter().map(|m| m.0).collect(),
        model_moves_hit: p.model_moves().iter().map(|m| m.1).collect(),
        confusion: c.confusion.iter().flatten().copied().collect(),
        observed_moves: c.observed_moves,
        skipped_moves: c.skipped_moves,
        online_checked: c.online_checked,
        online_hits: c.online_hits,
        online_part_checked: c.online_parts.iter().map(|x| x.0).collect(),
        online_part_hit: c.online_parts.iter().map(|x| x.1).collect(),
        taught_moves: c.taught_moves,
        taught_refused: c.taught_refused,
        online_resets: p.online().map_or(0, |o| o.counters.resets),
        ..messages::Report::default()
    }
}

impl AgentNode {
    /// Agent `index` (global: navigators first, then predators) of the scenario. Fails when a
    /// file it needs (predator checkpoint, opponent data) is missing or damaged.
    pub fn new(sc: &AgentScenario, index: usize, run_id: u64) -> Result<AgentNode, String> {
        let brain = if index < sc.navigators {
            let mut n = Navigator::new(
                index,
                sc.seed,
                &StateLayout::adapted(),
                sc.navigator.clone(),
            );
            if let Some(p) = run::predictor(sc, index)? {
                n = n.with_predictor(p);
            }
            Brain::Navigator(Box::new(n))
        } else {
            Brain::Predator(store::predator(sc, index - sc.navigators)?)
        };
        Ok(AgentNode {
            index,
            navigators: sc.navigators,
            agents: sc.agents(),
            run_id,
            brain,
            social: sc.navigator.social,
            at: None,
            finished: false,
            queued: Vec::new(),
            answered: BTreeMap::new(),
            asked: None,
            waiting_since: memas_bus::awake::AwakeInstant::now(),
            deadline_s: sc.runtime.deadline_s,
            awaiting: None,
            next_corr: 1,
            last_asked: None,
            admission: Admission::new(
                run_id,
                Limits {
                    agents: sc.agents(),
                    navigators: sc.navigators,
                    obs_state: StateLayout::adapted().len(),
                    navigator_state: StateLayout::adapted().len(),
                },
            ),
            shutdown: false,
            idle_ticks: 0,
            waiting: None,
            coord: Coordinator::new(index, sc.navigators, sc.agents()),
            snapshot: None,
            seed: sc.seed,
            predator_files: (sc.predator.checkpoints.clone(), sc.predator.record.clone()),
            fatal: None,
            saved: false,
            checkpoints: None,
            restored_at: None,
            greeted: false,
        })
    }

    /// Put an external policy in this agent's place (`memas.agent.run(policy)`): the node,
    /// its protocol and deadlines stay the same.
    pub fn with_policy(mut self, policy: Box<dyn crate::external::Policy>) -> AgentNode {
        match &mut self.brain {
            Brain::Navigator(n) => n.policy = Some(policy),
            Brain::Predator(p) => p.policy = Some(policy),
        }
        self
    }

    fn header(&self, kind: Kind, mission: u64, step: u32) -> Header {
        Header::new(self.run_id, self.index as u32, kind as u16, mission, step)
    }

    fn is_navigator(&self) -> bool {
        matches!(self.brain, Brain::Navigator(_))
    }

    fn hello(&self, out: &mut Outbox) {
        let navigator = self.is_navigator();
        out.send(
            Topic::Act(self.index as u32),
            hello_frame(self.run_id, self.index, navigator, 0),
        );
    }

    fn act(&self, mission: u64, step: u32, a: Action, out: &mut Outbox) {
        out.send(
            Topic::Act(self.index as u32),
            frame(
                self.header(Kind::Act, mission, step),
                &messages::Act {
                    action: a.index() as u8,
                },
            ),
        );
    }

    fn report(&self, mission: u64, out: &mut Outbox) {
        let peak_rss_kib = memas_bus::process::own_peak_rss_kib();
        let body = match &self.brain {
            Brain::Navigator(n) => messages::Report {
                fitness: n.fitness(),
                codes: n.codes() as u32,
                demos_requested: n.counters.demos_requested,
                demos_received: n.counters.demos_received,
                demos_served: n.counters.demos_served,
                rejected_frames: self.rejected_total(),
                rejected_by: self.rejected_list(),
                eps_action: n.td.eps_action(),
                cq: n.ae.cq,
                aq: n.ae.aq,
                bq: n.ae.bq,
                tuples_merged: n.counters.tuples_merged,
                teaches: n.teaches(),
                predictions: n.predictor.as_ref().map_or(0, |p| p.counters.predictions),
                prediction_s: n
                    .predictor
                    .as_ref()
                    .map_or(0.0, |p| p.counters.time.as_secs_f64()),
                train_s: n
                    .predictor
                    .as_ref()
                    .map_or(0.0, |p| p.counters.train.as_secs_f64()),
                prediction_hits: n.predictor.as_ref().map_or(0, |p| p.counters.hits),
                prediction_misses: n.predictor.as_ref().map_or(0, |p| p.counters.misses),
                confidences: n
                    .predictor
                    .as_ref()
                    .map_or(Vec::new(), Predictor::confidences),
                peak_rss_kib,
                last_step: self.at.map_or(0, |(_, step)| step),
                // the outcome of a demonstrated last move, for a teacher whose mission ended
                // (when the field is small enough: decided by the field alone)
                last_snapshot: self
                    .at
                    .filter(|&(m, step)| step > 0 && self.last_asked == Some((m, step - 1)))
                    .and(self.snapshot.clone())
                    .filter(|s| {
                        frame(self.header(Kind::Report, mission, 0), s).len()
                            <= memas_bus::codec::HEADER_LEN + messages::MAX_REPORT_SNAPSHOT
                    }),
                ..n.predictor
                    .as_ref()
                    .map_or_else(Default::default, accuracy_report)
            },
            Brain::Predator(p) => messages::Report {
                codes: p.codes() as u32,
                rejected_frames: self.rejected_total(),
                rejected_by: self.rejected_list(),
                peak_rss_kib,
                ..messages::Report::default()
            },
        };
        // quiet to the navigators, who need it only at the next mission's first observation,
        // which the world sends once it has every report; the world is rung on this agent's
        // action service, which only it reads
        out.send_quiet(
            Topic::Reports,
            frame(self.header(Kind::Report, mission, 0), &body),
        );
        out.wake(Topic::Act(self.index as u32));
    }

    fn on_obs(&mut self, bytes: &[u8], out: &mut Outbox) {
        let topic = Topic::Obs(self.index as u32);
        let Some((h, m)) = self
            .admission
            .admit::<messages::Obs>(topic, Kind::Obs, bytes, |s| s == WORLD)
        else {
            return;
        };
        let last = self
            .waiting
            .as_ref()
            .map(|(w, _)| (w.mission, w.step))
            .or(self.at);
        if last.is_some_and(|at| (h.mission, h.step) <= at) || self.waiting.is_some() {
            // a duplicate, from the past, or ahead of the lockstep
            return self.reject(topic, "stale");
        }
        if observation_from_msg(self.index, h.step, &m).is_none()
            || m.snapshot
                .as_ref()
                .is_some_and(|s| snapshot_from_msg(s).is_none())
        {
            return self.reject(topic, "invalid");
        }
        self.greeted = true;
        self.waiting = Some((h, m));
        self.waiting_since = memas_bus::awake::AwakeInstant::now();
        self.progress(out);
    }

    /// Is everything the waiting observation depends on in?
    fn ready(&self, h: &Header, m: &messages::Obs) -> bool {
        let Brain::Navigator(n) = &self.brain else {
            return true;
        };
        let ptl = n.social() == Social::Ptl;
        self.coord.ready(h.mission, h.step, ptl, &m.prev_rounds)
    }

    /// Process the waiting observation once it is ready.
    fn progress(&mut self, out: &mut Outbox) {
        let Some((h, m)) = self.waiting.take() else {
            return;
        };
        if !self.ready(&h, &m) {
            self.waiting = Some((h, m));
            return;
        }
        if h.step == 0 {
            self.checkpoint(h.mission);
        }
        let obs = observation_from_msg(self.index, h.step, &m).expect("checked on arrival");
        if self.at.is_none_or(|(mission, _)| mission != h.mission) {
            self.finished = false;
        }
        self.at = Some((h.mission, h.step));
        if let Brain::Navigator(n) = &mut self.brain {
            // PTL: merge the others' tuples of every round since the last observation, in
            // round order, then sender order
            for t in self.coord.take_tuples(&m.prev_rounds) {
                if let Some(a) = Action::new(t.action) {
                    n.merge(&t.state, a, t.q);
                }
            }
            if h.step == 0 {
                let peers = self.coord.peers(h.mission, n.as_peer());
                n.begin_mission(h.mission, &peers);
            }
        }
        self.snapshot = m.snapshot;
        self.decide(h, &obs, out);
        self.serve_queued(out);
    }

    fn decide(&mut self, h: Header, obs: &Observation, out: &mut Outbox) {
        match &mut self.brain {
            Brain::Predator(p) => {
                let a = p.observe(obs);
                if let Some(e) = p.failure.take() {
                    self.fatal = Some(e);
                    return;
                }
                if obs.active {
                    if let Some(a) = a {
                        self.act(h.mission, h.step, a, out);
                    }
                } else {
                    self.finished = true;
                    self.report(h.mission, out);
                }
            }
            Brain::Navigator(n) => {
                let snap = self.snapshot.as_ref().and_then(snapshot_from_msg);
                let (decision, learned) = n.observe(obs, snap.as_ref());
                let failure = n.failure.take();
                if n.social() == Social::Ptl {
                    let tuples = learned
                        .into_iter()
                        .map(|(state, a, q)| messages::Tuple {
                            state,
                            action: a.index() as u8,
                            q,
                        })
                        .collect();
                    let f = frame(
                        self.header(Kind::Tuples, h.mission, h.step),
                        &messages::Tuples { tuples },
                    );
                    // before an action, quiet: the world's next observation to each other
                    // navigator, which needs these tuples, follows that action. The last
                    // tuples of a mission are followed by no action, and wake their readers.
                    if matches!(decision, Decision::Act(_)) {
                        out.send_quiet(Topic::Ptl, f);
                    } else {
                        out.send(Topic::Ptl, f);
                    }
                }
                match decision {
                    Decision::Act(a) => self.act(h.mission, h.step, a, out),
                    Decision::Failed => self.fatal = failure,
                    Decision::Finished => {
                        self.finished = true;
                        self.report(h.mission, out);
                    }
                    Decision::Ask { teacher } => {
                        let corr = self.next_corr;
                        self.next_corr += 1;
                        let req = messages::DemoRequest {
                            corr,
                            teacher: teacher as u32,
                            state: obs.state.clone(),
                            valid: obs.valid.bits(),
                            snapshot: self.snapshot.clone(),
                        };
                        out.send(
                            Topic::DemoReq(teacher as u32),
                            frame(self.header(Kind::DemoRequest, h.mission, h.step), &req),
                        );
                        self.awaiting = Some((corr, h));
                        self.asked = Some((memas_bus::awake::AwakeInstant::now(), teacher as u32));
                        self.last_asked = Some((h.mission, h.step));
                    }
                }
            }
        }
    }

    fn on_report(&mut self, bytes: &[u8], out: &mut Outbox) {
        let agents = self.agents;
        let Some((h, r)) =
            self.admission
                .admit::<messages::Report>(Topic::Reports, Kind::Report, bytes, |s| {
                    (s as usize) < agents
                })
        else {
            return;
        };
        let j = h.sender as usize;
        let (snap, last_step) = (
            r.last_snapshot.as_ref().and_then(snapshot_from_msg),
            r.last_step,
        );
        match self.coord.add_report(j, h.mission, self.at, r) {
            Err(why) => self.reject(Topic::Reports, why),
            Ok(false) => {} // a predator's: for the world only
            Ok(true) => {
                if let (Brain::Navigator(n), Some(snap)) = (&mut self.brain, snap) {
                    n.student_outcome(j, h.mission, last_step, &snap);
                }
                self.progress(out);
            }
        }
    }

    fn on_tuples(&mut self, bytes: &[u8], out: &mut Outbox) {
        let navigators = self.navigators;
        let Some((h, t)) =
            self.admission
                .admit::<messages::Tuples>(Topic::Ptl, Kind::Tuples, bytes, |s| {
                    (s as usize) < navigators
                })
        else {
            return;
        };
        let j = h.sender;
        if j as usize == self.index {
            return; // our own broadcast
        }
        match self
            .coord
            .add_tuples(j, (h.mission, h.step), self.at, t.tuples)
        {
            Err(why) => self.reject(Topic::Ptl, why),
            Ok(()) => self.progress(out),
        }
    }

    /// Can a request for (mission, step) be answered now? (coordinator.rs)
    fn answerable(&self, mission: u64, step: u32) -> Option<bool> {
        answerable(self.at, self.finished, mission, step)
    }

    fn answer(&mut self, h: Header, req: &messages::DemoRequest, out: &mut Outbox) {
        self.answered.insert(h.sender, (h.mission, h.step));
        let Brain::Navigator(n) = &mut self.brain else {
            return;
        };
        let student = h.sender;
        let snap: Option<Snapshot> = req.snapshot.as_ref().and_then(snapshot_from_msg);
        let asker = Asker::Student {
            index: student as usize,
            mission: h.mission,
            step: h.step,
        };
        let valid = ActionSet::from_bits(req.valid);
        if let Some(s) = &snap {
            n.student_outcome(student as usize, h.mission, h.step, s);
        }
        let Some((a, allowed)) =
            n.demonstrate(&req.state, valid, snap.as_ref().map(|s| (s, asker)))
        else {
            if let Some(e) = n.failure.take() {
                self.fatal = Some(e);
            }
            return;
        };
        let body = messages::Demo {
            corr: req.corr,
            action: a.index() as u8,
            allowed: allowed.bits(),
            // as many as a demonstration may carry (the protocol's bound, not the machine's)
            predicted: {
                let mut moves = n.demonstrated_moves(asker);
                moves.truncate(messages::MAX_TAUGHT_MOVES);
                moves
            },
        };
        out.send(
            Topic::Demo(student),
            frame(self.header(Kind::Demo, h.mission, h.step), &body),
        );
    }

    fn serve_queued(&mut self, out: &mut Outbox) {
        let queued = std::mem::take(&mut self.queued);
        for (h, r) in queued {
            match self.answerable(h.mission, h.step) {
                Some(true) => self.answer(h, &r, out),
                Some(false) => self.queued.push((h, r)),
                None => self.reject(Topic::DemoReq(self.index as u32), "stale"),
            }
        }
    }

    fn on_demo_request(&mut self, bytes: &[u8], out: &mut Outbox) {
        let topic = Topic::DemoReq(self.index as u32);
        let (navigators, me) = (self.navigators, self.index);
        let student = |s: u32| (s as usize) < navigators && s as usize != me;
        let Some((h, r)) =
            self.admission
                .admit::<messages::DemoRequest>(topic, Kind::DemoRequest, bytes, student)
        else {
            return;
        };
        if r.teacher as usize != self.index {
            return self.reject(topic, "invalid");
        }
        // a student asks at most once a step: a request at or before its last one is a replay
        let at = (h.mission, h.step);
        let last = self.queued.iter().filter(|(q, _)| q.sender == h.sender);
        let asked = self.answered.get(&h.sender).into_iter().copied();
        if last
            .map(|(q, _)| (q.mission, q.step))
            .chain(asked)
            .any(|p| at <= p)
        {
            return self.reject(topic, "stale");
        }
        self.queued.push((h, r));
        self.serve_queued(out);
    }

    fn on_demo(&mut self, bytes: &[u8], out: &mut Outbox) {
        let topic = Topic::Demo(self.index as u32);
        let navigators = self.navigators;
        let Some((_, d)) = self
            .admission
            .admit::<messages::Demo>(topic, Kind::Demo, bytes, |s| (s as usize) < navigators)
        else {
            return;
        };
        let Some((corr, asked)) = self.awaiting else {
            return self.reject(topic, "unexpected");
        };
        if d.corr != corr {
            return self.reject(topic, "stale");
        }
        let Brain::Navigator(n) = &mut self.brain else {
            return;
        };
        let Some(a) = Action::new(d.action) else {
            return self.reject(topic, "action"); // admission checked it already
        };
        if !d.predicted.is_empty() {
            if let Some(snap) = self.snapshot.as_ref().and_then(snapshot_from_msg) {
                n.learn_taught(&snap, a, &d.predicted);
            }
        }
        if let Some(a) = n.on_demo(a, ActionSet::from_bits(d.allowed)) {
            self.awaiting = None;
            self.act(asked.mission, asked.step, a, out);
        } else if let Some(e) = n.failure.take() {
            self.fatal = Some(e);
        }
    }

    fn on_control(&mut self, bytes: &[u8], out: &mut Outbox) {
        let Some((h, c)) =
            self.admission
                .admit::<Control>(Topic::Control, Kind::Control, bytes, |s| s == WORLD)
        else {
            return;
        };
        if c != Control::Shutdown {
            return self.reject(Topic::Control, "body");
        }
        self.shutdown = true;
        if !self.saved {
            self.saved = true;
            if let Err(e) = self.save_files() {
                self.fatal = Some(e);
            }
        }
        out.send(
            Topic::Act(self.index as u32),
            frame(self.header(Kind::Control, h.mission, 0), &Control::Bye),
        );
    }

    /// Count a dropped frame under its service and reason (DESIGN.md invariant 5).
    fn reject(&mut self, topic: Topic, reason: &str) {
        self.admission.reject(topic, reason);
    }

    fn rejected_total(&self) -> u64 {
        self.admission.rejected.total()
    }

    fn rejected_list(&self) -> Vec<(String, u64)> {
        self.admission.rejected.entries()
    }
}

impl Node for AgentNode {
    fn label(&self) -> String {
        agent_label(self.navigators, self.index)
    }

    fn subscriptions(&self) -> Vec<Topic> {
        let i = self.index as u32;
        let mut v = vec![Topic::Obs(i), Topic::Control];
        if self.is_navigator() {
            v.push(Topic::Reports);
            if self.social.asks() {
                v.extend([Topic::DemoReq(i), Topic::Demo(i)]);
            }
            if self.social == Social::Ptl {
                v.push(Topic::Ptl);
            }
        }
        v
    }

    fn publications(&self) -> Vec<Topic> {
        let i = self.index as u32;
        let mut v = vec![Topic::Act(i), Topic::Reports, Topic::Status(i)];
        if self.is_navigator() && self.social == Social::Ptl {
            v.push(Topic::Ptl);
        }
        v
    }

    fn start(&mut self, out: &mut Outbox) {
        self.hello(out);
    }

    fn reject_frame(&mut self, topic: Topic, reason: &'static str) {
        self.reject(topic, reason);
    }

    fn on_frame(&mut self, topic: Topic, bytes: &[u8], out: &mut Outbox) {
        // each handler admits its frame (header first), as the world's do
        match topic {
            Topic::Obs(_) => self.on_obs(bytes, out),
            Topic::DemoReq(_) => self.on_demo_request(bytes, out),
            Topic::Demo(_) => self.on_demo(bytes, out),
            Topic::Control => self.on_control(bytes, out),
            Topic::Reports => self.on_report(bytes, out),
            Topic::Ptl => self.on_tuples(bytes, out),
            _ => self.reject(topic, "service"),
        }
    }

    fn on_idle(&mut self, _idle: Duration, out: &mut Outbox) -> Result<(), String> {
        // the hello is repeated until the first observation: the world may not have been
        // subscribed yet when this agent started
        if let Some(e) = &self.fatal {
            return Err(e.clone());
        }
        self.idle_ticks += 1;
        if !self.greeted && self.idle_ticks.is_multiple_of(4) {
            self.hello(out);
        }
        if let (Some((h, m)), Brain::Navigator(n)) = (&self.waiting, &self.brain) {
            if self.waiting_since.elapsed().as_secs_f64() > self.deadline_s {
                let ptl = n.social() == Social::Ptl;
                let missing = self.coord.missing(h.mission, h.step, ptl, &m.prev_rounds);
                let names: Vec<String> = missing
                    .iter()
                    .map(|(j, what)| {
                        format!("{}'s {what}", agent_label(self.navigators, *j as usize))
                    })
                    .collect();
                return Err(format!(
                    "deadline of {} s missed at mission {} step {}: waiting for {}",
                    self.deadline_s,
                    h.mission,
                    h.step,
                    names.join(", ")
                ));
            }
        }
        if let (Some((_, h)), Some((t0, teacher))) = (&self.awaiting, self.asked) {
            if t0.elapsed().as_secs_f64() > self.deadline_s {
                return Err(format!(
                    "deadline of {} s missed at mission {} step {}: waiting for {}'s demonstration",
                    self.deadline_s,
                    h.mission,
                    h.step,
                    agent_label(self.navigators, teacher as usize)
                ));
            }
        }
        Ok(())
    }

    fn status(&self) -> Option<(Topic, Vec<u8>)> {
        let (mission, step) = self.at.unwrap_or((0, 0));
        let (role, id, sr, codes, served, received, confidences, moves) = match &self.brain {
            Brain::Navigator(n) => (
                "navigator",
                self.index,
                n.fitness(),
                n.codes() as u32,
                n.counters.demos_served,
                n.counters.demos_received,
                n.predictor
                    .as_ref()
                    .map_or(Vec::new(), Predictor::confidences),
                n.predictor.as_ref().map_or((0, 0), Predictor::moves),
            ),
            Brain::Predator(p) => (
                "predator",
                self.index - self.navigators,
                0.0,
                p.codes() as u32,
                0,
                0,
                Vec::new(),
                (0, 0),
            ),
        };
        let st = messages::Status {
            role: role.into(),
            id: id as u32,
            pid: std::process::id(),
            mission,
            step,
            success_rate: sr,
            codes,
            demos_served: served,
            demos_received: received,
            rejected_frames: self.rejected_total(),
            rejected_by: self.rejected_list(),
            done: self.shutdown,
            confidences,
            moves_checked: moves.0,
            moves_hit: moves.1,
        };
        Some((
            Topic::Status(self.index as u32),
            frame(self.header(Kind::Status, mission, step), &st),
        ))
    }

    fn done(&self) -> bool {
        self.shutdown && self.fatal.is_none()
    }
}

#[cfg(test)]
mod tests;

//! The agents' process loop: a navigator or predator as a [`memas_bus::Node`]. This is the
//! one module of the crate that imports the bus; it decodes frames, feeds the state machines
//! of `machine`, and serves teacher requests from other agents at any time — a request for
//! (mission m, step t) is answered as soon as this agent has learned from its own step-t
//! observation (or its mission is over), so an answer never depends on timing.
//!
//! Here: the node, its frames' admission and the observation's path to a decision, with what
//! the agent's own step waits for ([`Pending`]). Beside it: `demos` (a student's request and a
//! teacher's answer), `report` (the agent's report and status), `coordinator` (the pure gates
//! that make the order of arrival not matter), `checkpoint`, and `run` (the process's `main`).

use std::time::Duration;

use memas_bus::admit::{Admission, Limits};
use memas_bus::awake::AwakeInstant;
use memas_bus::codec::Header;
use memas_bus::messages::{self, Control, Kind, WORLD};
use memas_bus::{Node, Outbox, Topic};
use memas_world::process::{agent_label, frame, observation_from_msg, snapshot_from_msg};
use memas_world::{Action, Observation, Snapshot, StateLayout};

use crate::machine::{Decision, Navigator};
use crate::predator::Predator;
use crate::scenario::{AgentScenario, Social};
use crate::store;

mod checkpoint;
mod coordinator;
mod demos;
mod pending;
mod report;
mod run;

use coordinator::Coordinator;
use demos::Requests;
use pending::{Arrived, Pending};

pub use checkpoint::{learnt_path, AGENT_CKPT_TAG, AGENT_CKPT_VERSION};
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
    /// What this agent's own step waits for: nothing, the other navigators, or a teacher.
    pending: Pending,
    /// As a teacher: the students' requests it holds (demos.rs).
    requests: Requests,
    /// How long any wait lasts: the world's deadline.
    deadline_s: f64,
    /// The correlation number of this student's next request.
    next_corr: u64,
    /// The (mission, step) this navigator last asked a teacher about (its report then carries
    /// its last snapshot when the teacher demonstrated its last move).
    last_request: Option<(u64, u32)>,
    /// The one admission layer (memas_bus::admit): what this agent takes and what it dropped
    /// (`sim/agent/0/obs: stale`).
    admission: Admission,
    shutdown: bool,
    idle_ticks: u64,
    /// The other agents' reports and tuples, and the gates on them (coordinator.rs).
    coord: Coordinator,
    /// The snapshot of the observation being decided (behaviour prediction): as it came, and
    /// converted.
    snapshot: Option<(messages::SnapshotMsg, Snapshot)>,
    seed: u64,
    /// The run's missions: a shutdown at the last one is the run's end, checkpointed.
    missions: u64,
    /// The end checkpoint still to write: the last mission, and since when it waits.
    end_due: Option<(u64, AwakeInstant)>,
    /// Where the predator's files go at shutdown (checkpoint folder, recording folder).
    predator_files: (String, String),
    /// Where a navigator's query log goes at shutdown (`navigator.prediction.queries`).
    queries_dir: String,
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

impl AgentNode {
    /// Agent `index` (global: navigators first, then predators) of the scenario. Fails when a
    /// file it needs (predator checkpoint, opponent data) is missing or damaged.
    pub fn new(sc: &AgentScenario, index: usize, run_id: u64) -> Result<AgentNode, String> {
        let brain = if index < sc.world.navigators {
            let (learnt, state) = match sc.evaluate.is_empty() {
                true => (None, None),
                false => {
                    let (n, s) = checkpoint::learnt_navigator(&sc.evaluate, index)?;
                    (Some(n.frozen()), s)
                }
            };
            let mut n = learnt.unwrap_or_else(|| {
                Navigator::new(
                    index,
                    sc.world.seed,
                    &StateLayout::adapted(),
                    sc.navigator.clone(),
                )
            });
            if let Some(mut p) = run::predictor(sc, index)? {
                if let Some(s) = state {
                    p.set_state(*s)?;
                }
                n = n.with_predictor(p);
            }
            Brain::Navigator(Box::new(n))
        } else {
            Brain::Predator(store::predator(sc, index - sc.world.navigators)?)
        };
        Ok(AgentNode {
            index,
            navigators: sc.world.navigators,
            agents: sc.agents(),
            run_id,
            brain,
            social: sc.navigator.social,
            at: None,
            finished: false,
            pending: Pending::Nothing,
            requests: Requests::default(),
            deadline_s: sc.world.runtime.deadline_s,
            next_corr: 1,
            last_request: None,
            admission: Admission::new(
                run_id,
                Limits {
                    agents: sc.agents(),
                    navigators: sc.world.navigators,
                    obs_state: StateLayout::adapted().len(),
                    navigator_state: StateLayout::adapted().len(),
                },
            ),
            shutdown: false,
            idle_ticks: 0,
            coord: Coordinator::new(index, sc.world.navigators, sc.agents()),
            snapshot: None,
            seed: sc.world.seed,
            missions: sc.world.missions,
            end_due: None,
            predator_files: (sc.predator.checkpoints.clone(), sc.predator.record.clone()),
            queries_dir: sc.navigator.prediction.queries.clone(),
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

    fn on_obs(&mut self, bytes: &[u8], out: &mut Outbox) {
        let topic = Topic::Obs(self.index as u32);
        let Some((h, m)) = self
            .admission
            .admit::<messages::Obs>(topic, Kind::Obs, bytes, |s| s == WORLD)
        else {
            return;
        };
        let behind = self.at.is_some_and(|at| (h.mission, h.step) <= at);
        if behind || !matches!(self.pending, Pending::Nothing) {
            // a duplicate, from the past, or ahead of the lockstep
            return self.reject(topic, "stale");
        }
        // converted once, here: what does not convert is refused
        let Some(observation) = observation_from_msg(self.index, h.step, &m) else {
            return self.reject(topic, "invalid");
        };
        let snapshot = match &m.snapshot {
            None => None,
            Some(s) => match snapshot_from_msg(s) {
                Some(s) => Some(s),
                None => return self.reject(topic, "invalid"),
            },
        };
        if !self.greeted {
            tracing::debug!(
                "first observation (mission {} step {}): the world has this agent's hello",
                h.mission,
                h.step
            );
        }
        self.greeted = true;
        self.pending = Pending::Peers {
            arrived: Box::new(Arrived {
                header: h,
                msg: m,
                observation,
                snapshot,
            }),
            since: AwakeInstant::now(),
        };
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

    /// Process the held observation once it is ready.
    fn progress(&mut self, out: &mut Outbox) {
        let Pending::Peers { arrived, .. } = &self.pending else {
            return;
        };
        if !self.ready(&arrived.header, &arrived.msg) {
            return;
        }
        let Pending::Peers { arrived, .. } = std::mem::replace(&mut self.pending, Pending::Nothing)
        else {
            unreachable!("matched above")
        };
        let Arrived {
            header: h,
            msg: m,
            observation: obs,
            snapshot,
        } = *arrived;
        if h.step == 0 {
            self.checkpoint(h.mission);
        }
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
                if h.mission.is_multiple_of(memas_world::mission::BLOCK as u64) {
                    // once a block: a rate a person can read
                    let c = &n.counters;
                    tracing::debug!(
                        "mission {}: fitness {:.2}, demonstrations asked {}, received {}, \
                         served {}, PTL tuples merged {}",
                        h.mission,
                        n.fitness(),
                        c.demos_requested,
                        c.demos_received,
                        c.demos_served,
                        c.tuples_merged
                    );
                }
                let peers = self.coord.peers(h.mission, n.as_peer());
                n.begin_mission(h.mission, &peers);
            }
        }
        self.snapshot = m.snapshot.zip(snapshot);
        self.decide(h, &obs, out);
        self.serve_requests(out);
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
                let snap = self.snapshot.as_ref().map(|(_, s)| s);
                let (decision, learned) = n.observe(obs, snap);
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
                            snapshot: self.snapshot.as_ref().map(|(m, _)| m.clone()),
                        };
                        self.ask(teacher, h, req, out);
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
        if !self.shutdown {
            tracing::debug!("shutdown at mission {}: saying bye", h.mission);
        }
        self.shutdown = true;
        if !self.saved {
            self.saved = true;
            if h.mission == self.missions {
                // the run's end: what a navigator learnt, for `memas evaluate`
                self.end_due(h.mission);
            }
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
        tracing::debug!("hello sent: every subscription of this agent exists");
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
        self.end_checkpoint_when_ready();
    }

    fn on_idle(&mut self, _idle: Duration, out: &mut Outbox) -> Result<(), String> {
        // the hello is repeated until the first observation: the world may not have been
        // subscribed yet when this agent started
        if let Some(e) = &self.fatal {
            return Err(e.clone());
        }
        self.idle_ticks += 1;
        self.end_checkpoint_when_ready();
        if !self.greeted && self.idle_ticks.is_multiple_of(4) {
            self.hello(out);
        }
        self.overdue().map_or(Ok(()), Err)
    }

    fn status(&self) -> Option<(Topic, Vec<u8>)> {
        Some(self.status_frame())
    }

    fn done(&self) -> bool {
        // (an end checkpoint still due is waited for, at most `END_WAIT`)
        self.shutdown && self.fatal.is_none() && self.end_due.is_none()
    }
}

#[cfg(test)]
mod tests;

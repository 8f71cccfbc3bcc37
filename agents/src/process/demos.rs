//! Demonstrations between navigators (MeMAS, the paper's Alg. 2 over the bus): a student's
//! request and the teacher's answer, and the state each side keeps — the students' requests a
//! teacher holds ([`Requests`]), and a student's own wait for its teacher
//! ([`Pending::Teacher`](super::Pending::Teacher)).

use std::collections::BTreeMap;

use memas_bus::codec::Header;
use memas_bus::messages::{self, Kind};
use memas_bus::{Outbox, Topic};
use memas_world::process::{frame, snapshot_from_msg};
use memas_world::{Action, ActionSet, Snapshot};

use super::coordinator::answerable;
use super::{AgentNode, Brain, Pending};
use crate::prediction::Asker;

/// The students' requests a teacher holds: those it cannot answer yet (it has not learned
/// from that step: [`answerable`]), and each student's last answered one.
#[derive(Debug, Default)]
pub(super) struct Requests {
    /// Requests waiting for this teacher's own step, in arrival order.
    waiting: Vec<(Header, messages::DemoRequest)>,
    /// Each student's last answered request (mission, step).
    answered: BTreeMap<u32, (u64, u32)>,
}

impl Requests {
    /// Is a request of `h`'s student at `h`'s (mission, step) later than every request of that
    /// student held or answered? A student asks at most once a step: one at or before its
    /// last one is a replay.
    fn is_new(&self, h: &Header) -> bool {
        let at = (h.mission, h.step);
        let held = self
            .waiting
            .iter()
            .filter(|(q, _)| q.sender == h.sender)
            .map(|(q, _)| (q.mission, q.step));
        let answered = self.answered.get(&h.sender).copied();
        held.chain(answered).all(|p| at > p)
    }
}

impl AgentNode {
    /// Can a request for (mission, step) be answered now? (coordinator.rs)
    fn answerable(&self, mission: u64, step: u32) -> Option<bool> {
        answerable(self.at, self.finished, mission, step)
    }

    /// A student's request for the step of `obs`: sent to `teacher`, and this agent's step
    /// waits for the answer.
    pub(super) fn ask(
        &mut self,
        teacher: usize,
        h: Header,
        req: messages::DemoRequest,
        out: &mut Outbox,
    ) {
        let corr = req.corr;
        out.send(
            Topic::DemoReq(teacher as u32),
            frame(self.header(Kind::DemoRequest, h.mission, h.step), &req),
        );
        self.pending = Pending::Teacher {
            teacher: teacher as u32,
            corr,
            obs: h,
            since: memas_bus::awake::AwakeInstant::now(),
        };
        self.last_request = Some((h.mission, h.step));
    }

    fn answer(&mut self, h: Header, req: &messages::DemoRequest, out: &mut Outbox) {
        self.requests.answered.insert(h.sender, (h.mission, h.step));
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

    /// Answer every held request this teacher can answer now; refuse those it never will.
    pub(super) fn serve_requests(&mut self, out: &mut Outbox) {
        let held = std::mem::take(&mut self.requests.waiting);
        for (h, r) in held {
            match self.answerable(h.mission, h.step) {
                Some(true) => self.answer(h, &r, out),
                Some(false) => self.requests.waiting.push((h, r)),
                None => self.reject(Topic::DemoReq(self.index as u32), "stale"),
            }
        }
    }

    pub(super) fn on_demo_request(&mut self, bytes: &[u8], out: &mut Outbox) {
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
        if !self.requests.is_new(&h) {
            return self.reject(topic, "stale");
        }
        self.requests.waiting.push((h, r));
        self.serve_requests(out);
    }

    pub(super) fn on_demo(&mut self, bytes: &[u8], out: &mut Outbox) {
        let topic = Topic::Demo(self.index as u32);
        let navigators = self.navigators;
        let Some((_, d)) = self
            .admission
            .admit::<messages::Demo>(topic, Kind::Demo, bytes, |s| (s as usize) < navigators)
        else {
            return;
        };
        let Pending::Teacher { corr, obs, .. } = self.pending else {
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
            if let Some((_, snap)) = &self.snapshot {
                n.learn_taught(snap, a, &d.predicted);
            }
        }
        if let Some(a) = n.on_demo(a, ActionSet::from_bits(d.allowed)) {
            self.pending = Pending::Nothing;
            self.act(obs.mission, obs.step, a, out);
        } else if let Some(e) = n.failure.take() {
            self.fatal = Some(e);
        }
    }
}

//! What an agent's own step waits for ([`Pending`]): nothing, the other navigators' reports
//! and PTL tuples for a held observation, or a teacher's demonstration — and the deadline of
//! each wait, an error naming whom it waits for ([`AgentNode::overdue`]).

use memas_bus::awake::AwakeInstant;
use memas_bus::codec::Header;
use memas_bus::messages;
use memas_world::process::agent_label;
use memas_world::{Observation, Snapshot};

use super::{AgentNode, Brain};
use crate::scenario::Social;

/// What an agent's own step waits for, one thing at a time: the world sends an agent its next
/// observation only after its action, so a held observation and an awaited demonstration never
/// meet. Every wait lasts at most the deadline from `since`, then fails naming whom it waits for.
#[derive(Debug)]
pub(super) enum Pending {
    /// Nothing: the next frame this agent's step needs is the world's observation.
    Nothing,
    /// The world's observation `obs`, held until what must come first is in: the other
    /// navigators' reports of the previous mission (at a mission start), and their PTL tuples
    /// of the previous round.
    Peers {
        arrived: Box<Arrived>,
        since: AwakeInstant,
    },
    /// The demonstration this student asked navigator `teacher` for (request `corr`) for the
    /// step of observation `obs`. It asked before the other navigators' actions reached the
    /// world, so its wait ends first and its error names the teacher, not the student blocked
    /// behind it (issue 16).
    Teacher {
        teacher: u32,
        corr: u64,
        obs: Header,
        since: AwakeInstant,
    },
}

/// An observation as it arrived, converted once (on arrival: one that does not convert is
/// refused there).
#[derive(Debug)]
pub(super) struct Arrived {
    pub(super) header: Header,
    pub(super) msg: messages::Obs,
    pub(super) observation: Observation,
    pub(super) snapshot: Option<Snapshot>,
}

impl AgentNode {
    /// The error of a wait past the deadline, naming whom it waits for.
    pub(super) fn overdue(&self) -> Option<String> {
        let (what, h) = match &self.pending {
            Pending::Nothing => return None,
            Pending::Peers { arrived, since } => {
                let (obs, msg) = (&arrived.header, &arrived.msg);
                if since.elapsed().as_secs_f64() <= self.deadline_s {
                    return None;
                }
                let Brain::Navigator(n) = &self.brain else {
                    return None; // a predator waits for no one
                };
                let ptl = n.social() == Social::Ptl;
                let missing = self
                    .coord
                    .missing(obs.mission, obs.step, ptl, &msg.prev_rounds);
                let names: Vec<String> = missing
                    .iter()
                    .map(|(j, what)| {
                        format!("{}'s {what}", agent_label(self.navigators, *j as usize))
                    })
                    .collect();
                (names.join(", "), obs)
            }
            Pending::Teacher {
                teacher,
                obs,
                since,
                ..
            } => {
                if since.elapsed().as_secs_f64() <= self.deadline_s {
                    return None;
                }
                let name = agent_label(self.navigators, *teacher as usize);
                (format!("{name}'s demonstration"), obs)
            }
        };
        Some(format!(
            "deadline of {} s missed at mission {} step {}: waiting for {what}",
            self.deadline_s, h.mission, h.step
        ))
    }
}

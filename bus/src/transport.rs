//! The `Transport` trait and the `Node` it drives (DESIGN.md invariant 2: one transport trait,
//! two transports). A node is a reactive state machine: it is started, fed frames and idle
//! ticks, and answers by putting frames in its [`Outbox`]. It never knows which transport
//! carries them.

use std::time::Duration;

use thiserror::Error;

use crate::topic::Topic;

/// Frames a node wants published, in order.
#[derive(Debug, Default)]
pub struct Outbox {
    frames: Vec<(Topic, Vec<u8>)>,
    /// For each frame: sent with [`Outbox::send_quiet`].
    quiet: Vec<bool>,
    /// Services to notify with no frame, after the frames ([`Outbox::wake`]).
    wakes: Vec<Topic>,
}

impl Outbox {
    pub fn send(&mut self, topic: Topic, frame: Vec<u8>) {
        self.frames.push((topic, frame));
        self.quiet.push(false);
    }

    /// Send `frame` without waking its readers: they take it at their next wake, which a
    /// frame or a [`Outbox::wake`] the node sends after it (in this outbox or later) must
    /// cause before they need it. A PTL tuple set followed by its sender's action is one:
    /// the world's next observation to each reader, which needs the tuples, comes only after
    /// that action (docs/protocol.md, "Quiet frames"). A topic whose frames may come quiet is drained at
    /// every wake ([`Topic::may_be_quiet`]), and at every tick, so a frame sent quiet
    /// where nothing follows it waits a tick, never forever. Over a transport with no
    /// notifications (in one process), the same as [`Outbox::send`].
    pub fn send_quiet(&mut self, topic: Topic, frame: Vec<u8>) {
        debug_assert!(
            topic.may_be_quiet(),
            "{} frames are never quiet",
            topic.name()
        );
        self.frames.push((topic, frame));
        self.quiet.push(topic.may_be_quiet());
    }

    /// Notify `topic`'s readers, with no frame, once this outbox's frames are out: the
    /// one reader that must take a quiet frame now is woken through a service that only it
    /// reads (a report, quiet to the navigators, rings the world on the agent's action
    /// service). Over a transport with no notifications, nothing.
    pub fn wake(&mut self, topic: Topic) {
        self.wakes.push(topic);
    }

    /// The services to notify with no frame, taken out.
    pub fn take_wakes(&mut self) -> Vec<Topic> {
        std::mem::take(&mut self.wakes)
    }

    pub fn take(&mut self) -> Vec<(Topic, Vec<u8>)> {
        self.quiet.clear();
        self.wakes.clear();
        std::mem::take(&mut self.frames)
    }

    /// The frames, each with whether it was sent quiet, taken out.
    pub fn take_marked(&mut self) -> impl Iterator<Item = (Topic, Vec<u8>, bool)> {
        let quiet = std::mem::take(&mut self.quiet);
        std::mem::take(&mut self.frames)
            .into_iter()
            .zip(quiet)
            .map(|((t, f), q)| (t, f, q))
    }

    /// The frames queued so far, oldest first.
    pub fn frames(&self) -> &[(Topic, Vec<u8>)] {
        &self.frames
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty() && self.wakes.is_empty()
    }
}

/// A participant of the run: the world or an agent.
pub trait Node {
    /// A short name for logs and the iceoryx2 node list, e.g. `navigator-2`.
    fn label(&self) -> String;
    /// The services it receives from (fixed for the run).
    fn subscriptions(&self) -> Vec<Topic>;
    /// The services it will publish on, opened before `start` so that no first message
    /// races the connection set-up of a new publisher. Others are opened on first use.
    fn publications(&self) -> Vec<Topic> {
        Vec::new()
    }
    /// Called once, after every subscription exists.
    fn start(&mut self, out: &mut Outbox);
    /// One received frame (untrusted bytes; over iceoryx2, its tag has verified).
    fn on_frame(&mut self, topic: Topic, frame: &[u8], out: &mut Outbox);
    /// A frame the transport dropped before the node saw it (a tag that does not verify),
    /// to be counted under its service and `reason`.
    fn reject_frame(&mut self, topic: Topic, reason: &'static str);
    /// Called at least every tick; `idle` is the time since the last frame arrived. An error
    /// ends the run of this node (e.g. a missed deadline).
    fn on_idle(&mut self, idle: Duration, out: &mut Outbox) -> Result<(), String>;
    /// A status frame for inspectors, published about every `status_every`.
    fn status(&self) -> Option<(Topic, Vec<u8>)>;
    /// The node has finished; the transport returns.
    fn done(&self) -> bool;
}

/// How a node's run ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunEnd {
    Done,
    /// SIGINT / SIGTERM.
    Interrupted,
}

#[derive(Debug, Error)]
pub enum BusError {
    #[error("iceoryx2: {0}")]
    Ipc(String),
    #[error("configuration: {0}")]
    Config(String),
    #[error("{0}")]
    Node(String),
}

/// Timing of a transport's loop (never part of any result).
#[derive(Debug, Clone, Copy)]
pub struct LoopTiming {
    /// Longest block before `on_idle` is called.
    pub tick: Duration,
    pub status_every: Duration,
    /// Spin this long before blocking (0: block at once): watching the doorbell's word, or
    /// without one the subscriptions.
    pub spin: Duration,
    /// Publish the frames a node sends quiet ([`Outbox::send_quiet`]) without a
    /// notification. Off in a run over hosts: a bridge relays what wakes it, and the frame
    /// that follows a quiet one may go to a reader on its own host, never waking the bridge.
    pub quiet: bool,
    /// Each process that is one reader of the run (the world, an agent) waits on a doorbell
    /// of its own that every publisher to it rings (`crate::ipc::door`), instead of a WaitSet
    /// over one listener per service. Every process of a run must agree (`runtime.doorbell`).
    pub doorbell: bool,
}

impl Default for LoopTiming {
    fn default() -> Self {
        LoopTiming {
            tick: Duration::from_millis(50),
            status_every: Duration::from_millis(250),
            spin: Duration::ZERO,
            quiet: true,
            doorbell: true,
        }
    }
}

impl LoopTiming {
    /// A bridge's timing: a launch over hosts waits on listeners (launch/src/run/spawn.rs),
    /// and a bridge reads for far processes, so it rings no doorbell.
    pub fn bridge() -> Self {
        LoopTiming {
            doorbell: false,
            ..LoopTiming::default()
        }
    }
}

/// Carries a node's frames until it is done.
pub trait Transport {
    fn run(&mut self, node: &mut dyn Node) -> Result<RunEnd, BusError>;
}

/// A node borrowed is a node (a driver holding `&mut` to nodes it does not own).
impl<N: Node + ?Sized> Node for &mut N {
    fn label(&self) -> String {
        (**self).label()
    }
    fn subscriptions(&self) -> Vec<Topic> {
        (**self).subscriptions()
    }
    fn publications(&self) -> Vec<Topic> {
        (**self).publications()
    }
    fn start(&mut self, out: &mut Outbox) {
        (**self).start(out)
    }
    fn on_frame(&mut self, topic: Topic, frame: &[u8], out: &mut Outbox) {
        (**self).on_frame(topic, frame, out)
    }
    fn reject_frame(&mut self, topic: Topic, reason: &'static str) {
        (**self).reject_frame(topic, reason)
    }
    fn on_idle(&mut self, idle: Duration, out: &mut Outbox) -> Result<(), String> {
        (**self).on_idle(idle, out)
    }
    fn status(&self) -> Option<(Topic, Vec<u8>)> {
        (**self).status()
    }
    fn done(&self) -> bool {
        (**self).done()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_outbox_keeps_which_frames_are_quiet_and_what_to_ring() {
        let mut out = Outbox::default();
        assert!(out.is_empty());
        out.send(Topic::Act(1), vec![1]);
        out.send_quiet(Topic::Ptl, vec![2]);
        out.wake(Topic::Act(1));
        out.send(Topic::Reports, vec![3]);
        assert!(!out.is_empty());
        let marked: Vec<_> = out.take_marked().collect();
        assert_eq!(
            marked,
            [
                (Topic::Act(1), vec![1], false),
                (Topic::Ptl, vec![2], true),
                (Topic::Reports, vec![3], false)
            ]
        );
        assert_eq!(out.take_wakes(), [Topic::Act(1)]);
        assert!(out.is_empty());
        // a transport with no notifications takes the frames and leaves nothing behind
        out.send_quiet(Topic::Reports, vec![4]);
        out.wake(Topic::Act(0));
        assert_eq!(out.take(), [(Topic::Reports, vec![4])]);
        assert!(out.is_empty());
    }
}

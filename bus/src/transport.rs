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
}

impl Outbox {
    pub fn send(&mut self, topic: Topic, frame: Vec<u8>) {
        self.frames.push((topic, frame));
    }

    pub fn take(&mut self) -> Vec<(Topic, Vec<u8>)> {
        std::mem::take(&mut self.frames)
    }

    /// The frames queued so far, oldest first.
    pub fn frames(&self) -> &[(Topic, Vec<u8>)] {
        &self.frames
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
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
    /// Spin this long watching the subscriptions before blocking (0: block at once).
    pub spin: Duration,
}

impl Default for LoopTiming {
    fn default() -> Self {
        LoopTiming {
            tick: Duration::from_millis(50),
            status_every: Duration::from_millis(250),
            spin: Duration::ZERO,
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

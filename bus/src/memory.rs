//! The in-memory transport: every node of a run in one process, one thread each, frames
//! passed through per-node queues. Delivery is reliable and in order per sender; the protocol
//! makes results independent of interleaving, so this transport and iceoryx2 give the same
//! digest.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use crate::topic::Topic;
use crate::transport::{BusError, LoopTiming, Node, Outbox, RunEnd, Transport};

#[derive(Default)]
struct Inbox {
    q: Mutex<VecDeque<(Topic, Vec<u8>)>>,
    cv: Condvar,
}

/// The routing table of one in-process run.
#[derive(Default)]
pub struct Hub {
    subs: Mutex<HashMap<Topic, Vec<Arc<Inbox>>>>,
    /// Frames published by anyone (for tests and inspection).
    published: std::sync::atomic::AtomicU64,
    /// Set (Ctrl-C): every node's loop ends with `RunEnd::Interrupted` within a tick.
    stop: std::sync::OnceLock<Arc<std::sync::atomic::AtomicBool>>,
}

impl Hub {
    pub fn new() -> Arc<Hub> {
        Arc::new(Hub::default())
    }

    /// An endpoint subscribed to `topics` from now on. Create every endpoint before starting
    /// any node, so nothing sent at start is lost.
    pub fn endpoint(self: &Arc<Self>, topics: &[Topic]) -> MemoryTransport {
        let inbox = Arc::new(Inbox::default());
        let mut subs = self.subs.lock().unwrap();
        for t in topics {
            subs.entry(*t).or_default().push(inbox.clone());
        }
        MemoryTransport {
            hub: self.clone(),
            inbox,
            timing: LoopTiming::default(),
        }
    }

    /// Publish `frame` on `topic` to every subscriber.
    pub fn publish(&self, topic: Topic, frame: &[u8]) {
        self.published
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let subs = self.subs.lock().unwrap();
        for ib in subs.get(&topic).into_iter().flatten() {
            ib.q.lock().unwrap().push_back((topic, frame.to_vec()));
            ib.cv.notify_one();
        }
    }

    /// End every node's loop, with `RunEnd::Interrupted`, once `flag` is set (at most a tick
    /// later: the loops look at every wake).
    pub fn stop_when(&self, flag: Arc<std::sync::atomic::AtomicBool>) {
        let _ = self.stop.set(flag);
    }

    fn stopped(&self) -> bool {
        self.stop
            .get()
            .is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed))
    }

    pub fn frames_published(&self) -> u64 {
        self.published.load(std::sync::atomic::Ordering::Relaxed)
    }
}

/// One node's endpoint of a [`Hub`].
pub struct MemoryTransport {
    hub: Arc<Hub>,
    inbox: Arc<Inbox>,
    timing: LoopTiming,
}

impl MemoryTransport {
    pub fn with_timing(mut self, t: LoopTiming) -> Self {
        self.timing = t;
        self
    }

    fn flush(&self, out: &mut Outbox) {
        for (t, f) in out.take() {
            self.hub.publish(t, &f);
        }
    }
}

impl Transport for MemoryTransport {
    fn run(&mut self, node: &mut dyn Node) -> Result<RunEnd, BusError> {
        crate::awake::began();
        let mut out = Outbox::default();
        node.start(&mut out);
        self.flush(&mut out);
        let mut last_frame = Instant::now();
        while !node.done() {
            let batch: Vec<(Topic, Vec<u8>)> = {
                let mut q = self.inbox.q.lock().unwrap();
                if q.is_empty() {
                    q = self.inbox.cv.wait_timeout(q, self.timing.tick).unwrap().0;
                }
                q.drain(..).collect()
            };
            crate::awake::woke(self.timing.tick);
            if self.hub.stopped() {
                return Ok(RunEnd::Interrupted);
            }
            if !batch.is_empty() {
                last_frame = Instant::now();
            }
            for (t, f) in batch {
                node.on_frame(t, &f, &mut out);
                self.flush(&mut out);
                if node.done() {
                    break;
                }
            }
            let idle: Duration = last_frame.elapsed();
            node.on_idle(idle, &mut out).map_err(BusError::Node)?;
            self.flush(&mut out);
        }
        Ok(RunEnd::Done)
    }
}

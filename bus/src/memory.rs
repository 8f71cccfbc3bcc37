//! The in-memory transport: every node of a run in one process, frames passed through
//! per-node queues; the nodes driven in turns from one thread ([`run_in_turns`]) or each on a
//! thread of its own ([`MemoryTransport::run`]). Delivery is reliable and in order per sender; the protocol
//! makes results independent of interleaving, so this transport and iceoryx2 give the same
//! digest.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use crate::topic::Topic;
use crate::transport::{BusError, LoopTiming, Node, Outbox, RunEnd, Transport};

#[derive(Default)]
struct Inbox {
    q: Mutex<Queue>,
    cv: Condvar,
}

/// A node's waiting frames, and whether its thread is blocked on them.
#[derive(Default)]
struct Queue {
    frames: VecDeque<(Topic, Vec<u8>)>,
    /// Set under the lock by a thread about to wait on the inbox's condition variable, so
    /// that a publisher notifies only then: a notification is a system call whether anyone
    /// waits or not, and the nodes driven in turns ([`run_in_turns`]) never wait (it was
    /// ≈ 12 % of an in-process run's time).
    waiting: bool,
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
            let waiting = {
                let mut q = ib.q.lock().unwrap();
                q.frames.push_back((topic, frame.to_vec()));
                q.waiting
            };
            // after the lock, so the woken thread does not block on it; a waiter that timed
            // out meanwhile gets a spurious wake-up, which it handles like a timeout
            if waiting {
                ib.cv.notify_one();
            }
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

    /// One turn of `node`: every frame of `batch` (taken from its inbox), in order, until it
    /// is done, then its idle call; the frames it sends are published as they come. Whether
    /// the batch held a frame.
    fn turn(
        &self,
        node: &mut dyn Node,
        batch: &mut VecDeque<(Topic, Vec<u8>)>,
        last_frame: &mut Instant,
        out: &mut Outbox,
    ) -> Result<bool, BusError> {
        let moved = !batch.is_empty();
        if moved {
            *last_frame = Instant::now();
        }
        while let Some((topic, f)) = batch.pop_front() {
            node.on_frame(topic, &f, out);
            self.flush(out);
            if node.done() {
                batch.clear();
            }
        }
        node.on_idle(last_frame.elapsed(), out)
            .map_err(BusError::Node)?;
        self.flush(out);
        Ok(moved)
    }
}

impl Transport for MemoryTransport {
    fn run(&mut self, node: &mut dyn Node) -> Result<RunEnd, BusError> {
        crate::awake::began();
        let mut out = Outbox::default();
        node.start(&mut out);
        self.flush(&mut out);
        let mut last_frame = Instant::now();
        let mut batch = VecDeque::new();
        while !node.done() {
            {
                let mut q = self.inbox.q.lock().unwrap();
                if q.frames.is_empty() {
                    q.waiting = true;
                    q = self.inbox.cv.wait_timeout(q, self.timing.tick).unwrap().0;
                    q.waiting = false;
                }
                std::mem::swap(&mut batch, &mut q.frames);
            }
            crate::awake::woke(self.timing.tick);
            if self.hub.stopped() {
                return Ok(RunEnd::Interrupted);
            }
            self.turn(node, &mut batch, &mut last_frame, &mut out)?;
        }
        Ok(RunEnd::Done)
    }
}

/// Drive every node of one run in the calling thread, in turns: each node handles every frame
/// waiting in its inbox, in order, and is given its idle call, then the next node; a round
/// that moves no frame and leaves none waiting waits a little. The protocol
/// makes results independent of the interleaving, so this gives the digest of one thread per
/// node, without a thread switch per message. The first node that fails ends the run (with
/// its index): nothing else can block, so nothing is left to shut down.
pub fn run_in_turns(
    nodes: &mut [(&mut MemoryTransport, &mut dyn Node)],
) -> Result<RunEnd, (usize, BusError)> {
    crate::awake::began();
    let Some(hub) = nodes.first().map(|(t, _)| t.hub.clone()) else {
        return Ok(RunEnd::Done);
    };
    let tick = nodes[0].0.timing.tick;
    let mut out = Outbox::default();
    for (t, n) in nodes.iter_mut() {
        n.start(&mut out);
        t.flush(&mut out);
    }
    let mut last_frame = vec![Instant::now(); nodes.len()];
    let mut batch = VecDeque::new();
    loop {
        if nodes.iter().all(|(_, n)| n.done()) {
            return Ok(RunEnd::Done);
        }
        crate::awake::woke(tick);
        if hub.stopped() {
            return Ok(RunEnd::Interrupted);
        }
        let mut moved = false;
        for (i, (t, n)) in nodes.iter_mut().enumerate() {
            if n.done() {
                continue;
            }
            std::mem::swap(&mut batch, &mut t.inbox.q.lock().unwrap().frames);
            // the idle call after every turn, as after every wake of a node's own loop: what
            // a node reports there (a deadline, a failed write) must not wait for a quiet round
            moved |= t
                .turn(&mut **n, &mut batch, &mut last_frame[i], &mut out)
                .map_err(|e| (i, e))?;
        }
        // a round that moved nothing, with nothing waiting for a node still running: the
        // nodes wait for a deadline or a drain; wait a little rather than spin
        let waiting = |(t, n): &(&mut MemoryTransport, &mut dyn Node)| {
            !n.done() && !t.inbox.q.lock().unwrap().frames.is_empty()
        };
        if !moved && !nodes.iter().any(waiting) {
            std::thread::sleep(Duration::from_millis(1).min(tick));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Takes `until` frames on its topic, answering each on the other's topic.
    struct Counter {
        me: Topic,
        peer: Topic,
        seen: Vec<u8>,
        until: usize,
        fail_on_idle: bool,
        idles: u32,
    }

    impl Node for Counter {
        fn label(&self) -> String {
            format!("{:?}", self.me)
        }
        fn subscriptions(&self) -> Vec<Topic> {
            vec![self.me]
        }
        fn start(&mut self, out: &mut Outbox) {
            if self.me == Topic::Control {
                out.send(self.peer, vec![0]);
            }
        }
        fn on_frame(&mut self, _topic: Topic, frame: &[u8], out: &mut Outbox) {
            self.seen.push(frame[0]);
            out.send(self.peer, vec![frame[0] + 1]);
        }
        fn reject_frame(&mut self, _topic: Topic, _reason: &'static str) {}
        fn on_idle(&mut self, _idle: Duration, _out: &mut Outbox) -> Result<(), String> {
            self.idles += 1;
            match self.fail_on_idle {
                true => Err("stuck".into()),
                false => Ok(()),
            }
        }
        fn status(&self) -> Option<(Topic, Vec<u8>)> {
            None
        }
        fn done(&self) -> bool {
            self.seen.len() >= self.until
        }
    }

    fn pair(until: usize, fail: bool) -> (Arc<Hub>, [MemoryTransport; 2], [Counter; 2]) {
        let hub = Hub::new();
        let node = |me, peer, until| Counter {
            me,
            peer,
            seen: Vec::new(),
            until,
            fail_on_idle: fail,
            idles: 0,
        };
        let a = node(Topic::Control, Topic::Reports, until);
        let b = node(Topic::Reports, Topic::Control, until);
        let ts = [
            hub.endpoint(&a.subscriptions()),
            hub.endpoint(&b.subscriptions()),
        ];
        (hub, ts, [a, b])
    }

    #[test]
    fn nodes_in_turns_exchange_in_order_and_end_when_all_are_done() {
        let (hub, [mut ta, mut tb], [mut a, mut b]) = pair(5, false);
        a.until = 4; // a's answer to its fourth frame (7) is b's fifth (8), and b's to it is lost
        let mut nodes: [(&mut MemoryTransport, &mut dyn Node); 2] =
            [(&mut ta, &mut a), (&mut tb, &mut b)];
        assert_eq!(run_in_turns(&mut nodes).ok(), Some(RunEnd::Done));
        assert_eq!(b.seen, [0, 2, 4, 6, 8]);
        assert_eq!(a.seen, [1, 3, 5, 7]);
        assert_eq!(hub.frames_published(), 10);
        // an idle call after every turn, as a node's own loop makes one after every wake
        assert!(a.idles >= 4 && b.idles >= 5, "{} {}", a.idles, b.idles);
    }

    #[test]
    fn a_node_that_fails_ends_the_run_naming_its_index_and_a_stop_interrupts() {
        // 0 of 1 frames: b waits for a frame that never comes, and its idle call fails
        let (_hub, [mut ta, mut tb], [mut a, mut b]) = pair(1, true);
        a.me = Topic::Act(0); // a sends nothing at start
        let mut nodes: [(&mut MemoryTransport, &mut dyn Node); 2] =
            [(&mut ta, &mut a), (&mut tb, &mut b)];
        let e = run_in_turns(&mut nodes).unwrap_err();
        assert_eq!(e.0, 0, "{e:?}");
        let (hub, [mut ta, mut tb], [mut a, mut b]) = pair(1, false);
        a.me = Topic::Act(0);
        let flag = Arc::new(std::sync::atomic::AtomicBool::new(true));
        hub.stop_when(flag);
        let mut nodes: [(&mut MemoryTransport, &mut dyn Node); 2] =
            [(&mut ta, &mut a), (&mut tb, &mut b)];
        assert_eq!(run_in_turns(&mut nodes).ok(), Some(RunEnd::Interrupted));
    }
}

//! A node's loop over iceoryx2: it blocks on its doorbell (`door.rs`) or on a WaitSet over
//! its services' listeners, with a tick so that deadlines are measured by a clock, then
//! drains what woke it — quiet services first, each within the caps of one wake — and hands
//! every frame whose tag verifies to the node.

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use iceoryx2::waitset::{WaitSet, WaitSetGuard, WaitSetRunResult};

use super::door::Door;
use super::{ipc_err, IpcTransport, Membership, Receiver};
use crate::auth::RunKey;
use crate::topic::{Reader, Topic};
use crate::transport::{BusError, Node, Outbox, RunEnd, Transport};

impl IpcTransport {
    /// Subscribe to `t` (with its QoS) and, unless the process waits on its doorbell
    /// (`listen` false), to its event service.
    fn subscribe(&mut self, t: Topic, listen: bool) -> Result<Subscription, BusError> {
        let q = t.qos(self.agents);
        let (ps, ev) = self.service(t)?;
        let sub = ps
            .subscriber_builder()
            .buffer_size(q.buffer)
            .create()
            .map_err(|e| ipc_err("subscriber", e))?;
        let listener = if listen {
            Some(
                ev.listener_builder()
                    .create()
                    .map_err(|e| ipc_err("listener", e))?,
            )
        } else {
            None
        };
        Ok(Subscription {
            topic: t,
            name: t.name(),
            sub,
            listener,
            // a publisher of the run's own on a static service cannot loan more than its
            // slice; on the others no frame decodes past the codec's limit
            longest: if q.grows {
                crate::codec::MAX_FRAME + crate::auth::TAG_LEN
            } else {
                q.initial_slice
            },
        })
    }
}

/// A process's own doorbell with what its slots stand for in the loop.
struct Doorbell {
    door: Door,
    /// The subscription of each doorbell slot.
    sub_of_slot: Vec<Option<usize>>,
    rung: Vec<usize>,
}

impl Doorbell {
    /// The doorbell of the node reading `subs`, if it is one reader of the run and the run's
    /// processes ring doorbells; else `None`, and it waits on its listeners.
    fn open(t: &IpcTransport, topics: &[Topic]) -> Result<Option<Doorbell>, BusError> {
        let Some(reader) = Reader::of(topics, t.agents).filter(|_| t.bells.is_some()) else {
            return Ok(None);
        };
        let door = Door::create(&t.prefix, reader, t.agents, topics)?;
        let mut sub_of_slot = vec![None; Topic::slots(t.agents)];
        for (k, topic) in topics.iter().enumerate() {
            if let Some(slot) = topic.slot(t.agents) {
                sub_of_slot[slot] = Some(k);
            }
        }
        Ok(Some(Doorbell {
            door,
            sub_of_slot,
            rung: Vec::with_capacity(topics.len()),
        }))
    }

    /// Wait for a ring (for at most `timeout`, after a spin of `spin`: [`Door::wait`]), taking
    /// the rings of what is already `fired` too, and add the subscriptions rung to `fired`.
    fn wait(
        &mut self,
        fired: &mut Vec<usize>,
        timeout: Duration,
        spin: Duration,
    ) -> WaitSetRunResult {
        self.door.wait(timeout, spin, &mut self.rung);
        let of_slot = |slot: &usize| self.sub_of_slot.get(*slot).copied().flatten();
        fired.extend(self.rung.iter().filter_map(of_slot));
        if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
            WaitSetRunResult::TerminationRequest
        } else {
            WaitSetRunResult::AllEventsHandled
        }
    }
}

/// One service a node receives from.
struct Subscription {
    topic: Topic,
    /// The service's name, under every tag.
    name: String,
    sub: Receiver,
    /// The event service's listener; none when the process waits on its doorbell.
    listener: Option<iceoryx2::port::listener::Listener<ipc::Service>>,
    /// The longest frame (with its tag) a process of the run can publish here — a static
    /// service's slice, else the codec's limit: a longer one is refused before its tag is
    /// computed.
    longest: usize,
}

/// The most frames a node's loop takes from one service in one wake: past it the deadlines
/// are checked ([`Node::on_idle`]) and the loop goes round again without blocking, so that a
/// flood keeps no node in its drain.
pub const WAKE_FRAMES: usize = 64;

/// The most bytes a node's loop verifies from one service in one wake (at least one frame
/// is taken, of at most the codec's limit): the tag's cost is linear in a frame's length,
/// and a stranger chooses it on the services whose slices grow.
pub const WAKE_BYTES: usize = 1 << 20;

/// The most frames refused by their length that a node's loop takes from one service in one
/// wake (each costs a comparison).
pub const WAKE_LONG: usize = 4096;

impl Transport for IpcTransport {
    fn run(&mut self, node: &mut dyn Node) -> Result<RunEnd, BusError> {
        let Membership::Member(key) = self.membership.clone() else {
            return Err(BusError::Config(
                "an inspector cannot run a node of the run".into(),
            ));
        };
        let topics = node.subscriptions();
        // a process that is one reader of the run waits on its doorbell, when the run's
        // processes ring them; any other on a WaitSet over its services' listeners
        let door = Doorbell::open(self, &topics)?;
        let subs: Vec<Subscription> = topics
            .iter()
            .map(|&t| self.subscribe(t, door.is_none()))
            .collect::<Result<_, _>>()?;
        // a process with a doorbell has no listeners, and so no WaitSet
        let ws = match door {
            None => Some(
                WaitSetBuilder::new()
                    .create::<ipc::Service>()
                    .map_err(|e| ipc_err("waitset", e))?,
            ),
            Some(_) => None,
        };
        let mut waits = Waits::new(door, ws.as_ref(), &subs)?;
        for t in node.publications() {
            self.open_publisher(t)?;
        }
        crate::awake::began();
        let mut out = Outbox::default();
        node.start(&mut out);
        self.flush(&mut out)?;
        let mut last_frame = Instant::now();
        let mut last_status: Option<Instant> = None;
        // the subscriptions whose listener fired in this wake, in subscription order
        let mut fired: Vec<usize> = Vec::with_capacity(subs.len());
        // those whose frames may come without a notification (Outbox::send_quiet): drained
        // at every wake, first, for they were sent before the frame that woke this one
        let quiet: Vec<usize> = (0..subs.len())
            .filter(|&k| subs[k].topic.may_be_quiet())
            .collect();
        let mut drain: Vec<usize> = Vec::with_capacity(subs.len());
        let mut spent = vec![Spent::default(); subs.len()];
        // a service was left with frames at its cap in the last wake: look again at once
        let mut more = false;
        let mut last_full = Instant::now();
        while !node.done() {
            fired.clear();
            if more {
                with_samples(&subs, &mut fired);
            }
            // the wait's timeout is what is left of the tick since the last full drain, so
            // that a frame no ring told of waits a tick at most
            let left = self.timing.tick.saturating_sub(last_full.elapsed());
            // after a capped drain the wait does not block, but it is still made: it is where
            // a Ctrl-C shows, and a flood must not hide one
            let r = waits.wait(&subs, &mut fired, more, left, self.timing.spin)?;
            crate::awake::woke(self.timing.tick);
            // `Interrupt` is any EINTR, not only SIGINT: a continue after Ctrl-Z or
            // SIGSTOP gives one too, and that must not end the run. A SIGINT or SIGTERM is
            // caught by iceoryx2's handler and shows as a `TerminationRequest` on the next
            // wait.
            if r == WaitSetRunResult::TerminationRequest {
                return Ok(RunEnd::Interrupted);
            }
            // every service at least once a tick, whatever rings: a ring lost (a stranger's,
            // or one rung before its door was open) holds its frame back a tick at most
            if last_full.elapsed() >= self.timing.tick {
                fired.clear();
            }
            if fired.is_empty() {
                last_full = Instant::now();
                waits.restore();
            }
            // a reader with a doorbell is told of its quiet frames too (`Bells::mark`)
            drain_order(&subs, &mut fired, &quiet, waits.door.is_none(), &mut drain);
            more = false;
            spent.fill(Spent::default());
            let mut cx = Drain {
                subs: &subs,
                quiet: &quiet,
                key: &key,
                last_frame: &mut last_frame,
                spent: &mut spent,
            };
            for &k in &drain {
                more |= self.drain_service(k, &mut cx, node, &mut out)?;
            }
            node.on_idle(last_frame.elapsed(), &mut out)
                .map_err(BusError::Node)?;
            self.flush(&mut out)?;
            if last_status.is_none_or(|t| t.elapsed() >= self.timing.status_every) || node.done() {
                self.publish_status(node)?;
                last_status = Some(Instant::now());
            }
        }
        drop(waits);
        Ok(RunEnd::Done)
    }
}

/// How a node's loop waits: on its doorbell, or (without one) on a WaitSet over its
/// services' listeners.
struct Waits<'ws, 'l> {
    door: Option<Doorbell>,
    ws: Option<&'ws WaitSet<ipc::Service>>,
    guards: Vec<WaitSetGuard<'ws, 'l, ipc::Service>>,
}

impl<'ws, 'l> Waits<'ws, 'l> {
    /// The waits of a loop over `subs`: its doorbell if it has one, else `ws` with every
    /// listener of `subs` attached.
    fn new(
        door: Option<Doorbell>,
        ws: Option<&'ws WaitSet<ipc::Service>>,
        subs: &'l [Subscription],
    ) -> Result<Self, BusError> {
        let mut guards = Vec::new();
        if let (None, Some(ws)) = (&door, ws) {
            for l in subs.iter().filter_map(|s| s.listener.as_ref()) {
                guards.push(
                    ws.attach_notification(l)
                        .map_err(|e| ipc_err("attach", e))?,
                );
            }
        }
        Ok(Waits { door, ws, guards })
    }

    /// At a full drain: what a stranger may have cleared of the door's mask or header, back
    /// ([`Door::restore`]).
    fn restore(&self) {
        if let Some(door) = &self.door {
            door.door.restore();
        }
    }

    /// One wait of the loop, for at most `left` (not at all after a capped drain, `more`),
    /// after a spin of `spin`; what woke it goes into `fired`.
    fn wait(
        &mut self,
        subs: &[Subscription],
        fired: &mut Vec<usize>,
        more: bool,
        left: Duration,
        spin: Duration,
    ) -> Result<WaitSetRunResult, BusError> {
        match (&mut self.door, self.ws) {
            (Some(door), _) => {
                // a doorbell spins on its own word (`Door::wait`)
                let block = fired.is_empty() && !more;
                let timeout = if block { left } else { Duration::ZERO };
                Ok(door.wait(fired, timeout, spin))
            }
            (None, Some(ws)) => {
                // a frame that comes within the spin is taken without blocking (its
                // notification is drained below, or wakes the next wait for nothing)
                if fired.is_empty() && !spin.is_zero() {
                    spin_for_samples(subs, fired, spin);
                }
                wait_on_listeners(ws, &self.guards, fired, more, left)
            }
            (None, None) => unreachable!("a node without a doorbell has a WaitSet"),
        }
    }
}

/// The WaitSet's wait of a node's loop (a process without a doorbell): none if the spin found
/// something, with a zero timeout after a capped drain, else for at most `tick`; the
/// subscriptions whose listener fired go into `fired`.
fn wait_on_listeners(
    ws: &WaitSet<ipc::Service>,
    guards: &[WaitSetGuard<'_, '_, ipc::Service>],
    fired: &mut Vec<usize>,
    more: bool,
    tick: Duration,
) -> Result<WaitSetRunResult, BusError> {
    if !fired.is_empty() && !more {
        return Ok(WaitSetRunResult::AllEventsHandled);
    }
    ws.wait_and_process_once_with_timeout(
        |id| {
            fired.extend((0..guards.len()).filter(|&k| id.has_event_from(&guards[k])));
            CallbackProgression::Continue
        },
        if more { Duration::ZERO } else { tick },
    )
    .map_err(|e| ipc_err("wait", e))
}

/// The services to drain in this wake, into `drain` in order: those whose frames may come
/// without a notification (`quiet`) first, for they were sent before the frame that woke
/// this one, then those that `fired` — every service when none fired (a wake of the tick
/// alone, or a tick since the last such drain), so that a sample that came without a
/// notification (a service's history on connecting) waits at most a tick. The fired
/// listeners' notifications are taken.
fn drain_order(
    subs: &[Subscription],
    fired: &mut Vec<usize>,
    quiet: &[usize],
    quiet_always: bool,
    drain: &mut Vec<usize>,
) {
    fired.sort_unstable();
    fired.dedup();
    if fired.is_empty() {
        fired.extend(0..subs.len());
    }
    for l in fired.iter().filter_map(|&k| subs[k].listener.as_ref()) {
        let _ = l.try_wait(|_| {});
    }
    drain.clear();
    drain.extend(
        quiet
            .iter()
            .filter(|k| quiet_always || fired.binary_search(k).is_ok()),
    );
    drain.extend(fired.iter().filter(|k| !quiet.contains(k)));
}

/// Whether `s` has a sample waiting (a failed connection counts as none: its receive fails).
fn has_samples(s: &Subscription) -> bool {
    s.sub.has_samples().unwrap_or(false)
}

/// Every subscription that has a sample waiting, into `fired`.
fn with_samples(subs: &[Subscription], fired: &mut Vec<usize>) {
    fired.extend((0..subs.len()).filter(|&k| has_samples(&subs[k])));
}

/// Watch every subscription for a sample for at most `spin`, without blocking: the first
/// that has one goes into `fired`.
fn spin_for_samples(subs: &[Subscription], fired: &mut Vec<usize>, spin: Duration) {
    let until = Instant::now() + spin;
    while fired.is_empty() && Instant::now() < until {
        with_samples(subs, fired);
        std::hint::spin_loop();
    }
}

/// What a node's drains share in one wake.
struct Drain<'a> {
    subs: &'a [Subscription],
    /// The subscriptions whose frames may come without a notification.
    quiet: &'a [usize],
    key: &'a RunKey,
    last_frame: &'a mut Instant,
    /// What this wake has taken from each subscription, against the caps: shared by a quiet
    /// service's drains before each notified frame, so that they stay within one wake's caps.
    spent: &'a mut [Spent],
}

/// What one wake has taken from a service.
#[derive(Debug, Clone, Copy, Default)]
struct Spent {
    frames: usize,
    bytes: usize,
    /// Frames refused by their length: each costs a comparison, so they count apart and a
    /// flood of them crowds no frame of the run out of the caps.
    long: usize,
}

impl Spent {
    fn capped(&self) -> bool {
        self.frames == WAKE_FRAMES || self.bytes >= WAKE_BYTES || self.long == WAKE_LONG
    }
}

impl IpcTransport {
    /// Publish the node's status, if it has one (for `memas ps` and `memas top`).
    fn publish_status(&mut self, node: &dyn Node) -> Result<(), BusError> {
        if let Some((t, f)) = node.status() {
            self.publish(t, &f)?;
        }
        Ok(())
    }

    /// Take the frames waiting on subscription `k`, each checked (its length, then its tag)
    /// and handed to `node`, what it sends flushed after each — at most the caps of one wake
    /// ([`WAKE_FRAMES`], [`WAKE_BYTES`], [`WAKE_LONG`]): true when a cap stopped it.
    ///
    /// Before a frame of a notified service is handed over, the quiet services' queues are
    /// drained: whatever a sender sent quietly before that frame is in them already, so a quiet
    /// frame is never handled after a frame its sender sent after it, whatever became of its
    /// mark on the doorbell (a stranger may clear one; a door not yet open when it was sent
    /// takes none) and whatever woke this drain.
    #[inline]
    fn drain_service(
        &mut self,
        k: usize,
        cx: &mut Drain<'_>,
        node: &mut dyn Node,
        out: &mut Outbox,
    ) -> Result<bool, BusError> {
        let s = &cx.subs[k];
        let quiet_first = !s.topic.may_be_quiet();
        let mut more = false;
        loop {
            if cx.spent[k].capped() {
                return Ok(true);
            }
            let sample = match s.sub.receive() {
                Ok(Some(x)) => x,
                Ok(None) => return Ok(more),
                Err(e) => return Err(ipc_err("receive", e)),
            };
            if sample.payload().len() > s.longest {
                cx.spent[k].long += 1;
                node.reject_frame(s.topic, "too_long");
                continue;
            }
            cx.spent[k].frames += 1;
            cx.spent[k].bytes += sample.payload().len();
            match cx.key.open(&s.name, sample.payload()) {
                Ok(frame) => {
                    if quiet_first {
                        for q in 0..cx.quiet.len() {
                            if has_samples(&cx.subs[cx.quiet[q]]) {
                                more |= self.drain_service(cx.quiet[q], cx, node, out)?;
                            }
                        }
                    }
                    *cx.last_frame = Instant::now();
                    node.on_frame(s.topic, frame, out);
                }
                Err(e) => node.reject_frame(s.topic, e.reason()),
            }
            drop(sample);
            self.flush(out)?;
        }
    }
}

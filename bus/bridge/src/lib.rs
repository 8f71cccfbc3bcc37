//! Across hosts (issue 15; DESIGN.md invariant 7): a run spread over several iceoryx2 domains —
//! machines, or domains of their own on one machine — has one bridge per domain, and zenoh
//! carries every byte between them. A bridge relays exactly the services that cross its
//! domain's border for the run's [`Placement`]: what a process of its domain publishes and a
//! process elsewhere reads goes out, what a process elsewhere publishes and one of its domain
//! reads comes in. No rule or agent knows where a peer runs.
//!
//! **On the wire** a frame is a zenoh sample on the key of its service's name (`sim/agent/3/obs`)
//! under the run's zenoh namespace (`memas/<run id>`, set by [`zenoh_config`]), so two runs on
//! one zenoh network never hear each other; its payload is the frame with its tag
//! ([`memas_bus::auth`]), so a bridge admits from the network only frames made with the run key,
//! as every transport does, and a receiver checks the tag again. Samples are sent reliable,
//! express, with congestion control `Block` (lockstep bounds what is in flight, as on one
//! host). A bridge listens only on the endpoints it is given.
//!
//! **No echo.** zenoh would hand a session its own puts: a bridge hears only other sessions
//! (`Locality::Remote` both ways), and the out direction sends only frames whose sender runs in
//! its domain, so a frame crosses each border once — with both export and import of the
//! mission reports, an echo loop grew to 80 000 duplicates in a few missions before this.
//!
//! **Two directions, two threads, and a heart.** Out: a node of the domain subscribed to the services that
//! go out ([`IpcTransport`] with its tag checks), putting each frame of a process of this
//! domain on zenoh — a frame on a service that also comes in (the mission reports) whose sender
//! is elsewhere was brought in by this bridge and is not sent back. In: zenoh's arrivals,
//! in order, through a channel to a second node that publishes each (tagged again with the run
//! key) and notifies, so a wake-up never comes before its frame. The in-node has a publisher
//! per far sender ([`Placement::far_senders`]), so every sender keeps the queue to each reader
//! it would have on one host, and it admits only frames of those senders. Nothing comes in
//! until the out node is subscribed (an agent's hello brought in early could be answered with
//! an observation the out node would not yet hear), and a failure of either thread stops the
//! bridge, which the launcher sees as a link lost.
//!
//! **Alive or lost.** Every bridge beats on zenoh with the run key, and a beat proves its host
//! alive only by echoing a nonce the receiver issued within the lease (`alive.rs`); a host
//! silent for a lease is lost and the bridge stops, which the launcher reports as a lost link.
//! The heart ([`Heart`]) does it on a thread of its own, its beats at a zenoh priority of their
//! own, so a data put blocked on a congested link neither delays them nor hides a loss.
//!
//! The rooms: `placement.rs` (who runs where, so what crosses), `config.rs` (zenoh's settings
//! and `memas router`), `alive.rs` (the heartbeats), and here the two directions.
//!
//! `Block` means a slow peer slows the run; zenoh still closes a link that stays blocked past
//! its `wait_before_close`, and what it held is gone — the run then stops at the world's
//! deadline, which names the process and its host, never a silent difference.

#![forbid(unsafe_code)]

mod alive;
mod config;
mod placement;

pub use config::{endpoint_supported, namespace, serve_router, zenoh_config, Links, SHIPPED, TLS};
pub use placement::{Crossing, Placement};

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;

use zenoh::Wait;

use memas_bus::auth::RunKey;
use memas_bus::codec::decode_header;
use memas_bus::ipc::{Config, IpcTransport, Membership};
use memas_bus::topic::Topic;
use memas_bus::transport::{BusError, LoopTiming, Node, Outbox, Transport};

/// What one bridge did, for its log.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Relayed {
    pub out: u64,
    pub into: u64,
    /// Frames from zenoh whose tag did not verify (not made with the run key).
    pub refused: u64,
    /// Frames from zenoh dropped before any check: too long for their service, or the queue
    /// to the publishing thread full ([`IN_BYTES`]).
    pub dropped: u64,
}

/// A bridge's settings.
pub struct BridgeSpec {
    pub run_id: String,
    pub placement: Placement,
    /// This bridge's domain.
    pub domain: usize,
    pub zenoh: zenoh::Config,
    pub timing: LoopTiming,
    /// The name of each domain's host, for the messages (empty: "domain N").
    pub host_names: Vec<String>,
}

/// Run the bridge of `spec.domain` (its iceoryx2 config `cfg`) until SIGINT or SIGTERM: the
/// launcher stops it once every process it serves has ended.
pub fn run(spec: BridgeSpec, cfg: &Config, key: RunKey) -> Result<Relayed, BusError> {
    let crossing = spec.placement.crossing(spec.domain);
    let agents = spec.placement.agents.len();
    let run_id = memas_bus::process::parse_run_id(&spec.run_id)?;
    let session = zenoh::open(spec.zenoh)
        .wait()
        .map_err(|e| BusError::Config(format!("zenoh session: {}", config::zenoh_words(e))))?;
    tracing::info!(
        "bridge of domain {}: out {:?}, in {:?}, zenoh id {}",
        spec.domain,
        crossing.out.iter().map(Topic::name).collect::<Vec<_>>(),
        crossing.into.iter().map(Topic::name).collect::<Vec<_>>(),
        session.zid()
    );
    // in: zenoh's callback threads hand each arrival to the publishing thread
    let (tx, rx) = mpsc::channel::<(Topic, Vec<u8>)>();
    let shared = Arc::new(Shared::new(spec.domain)?);
    // only other sessions' samples, and a heartbeat subscriber (liveliness)
    let _sub = subscribe_frames(&session, &crossing.into, agents, shared.clone(), tx)?;
    let _alive = subscribe_beats(&session, &key, run_id, spec.domain, shared.clone())?;
    let into = spawn_relay_in(
        cfg,
        (&spec.run_id, &spec.placement, spec.domain),
        &key,
        crossing.into.clone(),
        rx,
        shared.clone(),
    );
    let heart = Heart {
        session: session.clone(),
        key: key.clone(),
        run_id,
        domain: spec.domain,
        host_names: spec.host_names.clone(),
    }
    .spawn(shared.clone());
    // whatever ends this function (an error setting up the out node included) stops the
    // in-thread and the heart
    let _stopping = Stopping(shared.clone());
    let mut out = RelayOut {
        label: format!("bridge-{}-out", spec.domain),
        topics: crossing.out.clone(),
        placement: spec.placement.clone(),
        domain: spec.domain,
        session: session.clone(),
        key: key.clone(),
        sent: 0,
        error: None,
        shared: shared.clone(),
        refusals: Default::default(),
    };
    let mut t = IpcTransport::new(
        cfg,
        &spec.run_id,
        &out.label,
        agents,
        spec.timing,
        Membership::Member(key),
    )?;
    // a domain's services exist before its processes come, with the run's QoS
    t.create_all()?;
    let end = t.run(&mut out);
    shared.stop.store(true, Ordering::SeqCst);
    let (sent, error) = (out.sent, out.error.take());
    // zenoh's close waits up to 10 s for a link to a host gone or frozen, and the launcher's
    // verdict would wait with it: every frame of the run has been put by now, so the close
    // gets CLOSE_WAIT, and a close still under way ends with the process
    within(CLOSE_WAIT, move || {
        let _ = heart.join();
        drop((out, _sub, _alive, session))
    });
    let (into, refused) = into
        .join()
        .map_err(|_| BusError::Node("the bridge's in-thread panicked".into()))??;
    let refused = refused + shared.refused_beats.load(Ordering::SeqCst);
    if let Some(e) = error {
        return Err(BusError::Node(e));
    }
    end?;
    let dropped = shared.dropped.load(Ordering::SeqCst);
    tracing::info!(
        "bridge of domain {} stopped: {} frames out, {into} in, {refused} refused, {dropped} \
         dropped from zenoh (too long, or the queue full)",
        spec.domain,
        sent
    );
    Ok(Relayed {
        out: sent,
        into,
        refused,
        dropped,
    })
}

/// The in-thread: it publishes into this domain what `rx` brings from the others
/// ([`relay_in`]); its failure fails the bridge.
fn spawn_relay_in(
    cfg: &Config,
    (run_id, placement, domain): (&str, &Placement, usize),
    key: &RunKey,
    topics: Vec<Topic>,
    rx: mpsc::Receiver<(Topic, Vec<u8>)>,
    shared: Arc<Shared>,
) -> std::thread::JoinHandle<Result<(u64, u64), BusError>> {
    let (cfg, key) = (cfg.clone(), key.clone());
    let (run_id, placement) = (run_id.to_string(), placement.clone());
    std::thread::spawn(move || {
        let r = relay_in(&cfg, &run_id, &placement, domain, &topics, key, rx, &shared);
        if let Err(e) = &r {
            shared.fail(format!("the bridge's in-thread: {e}"));
        }
        r
    })
}

/// Run `f` on a thread of its own and wait for it at most `wait`: what is still under way
/// then ends with the process.
fn within(wait: Duration, f: impl FnOnce() + Send + 'static) {
    let running = std::thread::spawn(f);
    let t0 = std::time::Instant::now();
    while !running.is_finished() && t0.elapsed() < wait {
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The subscriber that hands other sessions' frames on `into`, in order, to the publishing
/// thread through `tx` — bounded in bytes: a frame longer than its service allows is dropped
/// before it is copied, and past [`IN_BYTES`] waiting every arrival is dropped, each counted
/// (issue 29: the channel was unbounded and filled before any check). This bridge's own puts
/// are not brought back in.
fn subscribe_frames(
    session: &zenoh::Session,
    into: &[Topic],
    agents: usize,
    shared: Arc<Shared>,
    tx: mpsc::Sender<(Topic, Vec<u8>)>,
) -> Result<zenoh::pubsub::Subscriber<()>, BusError> {
    let names: Vec<(String, Topic, usize)> = into
        .iter()
        .map(|t| (t.name(), *t, longest_from_zenoh(*t, agents)))
        .collect();
    session
        .declare_subscriber("sim/**")
        .allowed_origin(zenoh::sample::Locality::Remote)
        .callback(move |s| {
            let k = s.key_expr().as_str();
            let Some((_, t, longest)) = names.iter().find(|(n, ..)| n == k) else {
                return;
            };
            let len = s.payload().len();
            if len > *longest || shared.queued.fetch_add(len, Ordering::SeqCst) + len > IN_BYTES {
                if len <= *longest {
                    shared.queued.fetch_sub(len, Ordering::SeqCst);
                }
                shared.dropped.fetch_add(1, Ordering::SeqCst);
                return;
            }
            let _ = tx.send((*t, s.payload().to_bytes().into_owned()));
        })
        .wait()
        .map_err(|e| BusError::Config(format!("zenoh subscriber: {e}")))
}

/// The subscriber of the other bridges' heartbeats: a beat proves its domain alive only by
/// echoing one of this bridge's recent nonces (alive.rs); a beat of anyone else, or a replay,
/// is refused or changes nothing (issue 29: a stranger's liveliness token hid a lost host).
fn subscribe_beats(
    session: &zenoh::Session,
    key: &RunKey,
    run_id: u64,
    own: usize,
    shared: Arc<Shared>,
) -> Result<zenoh::pubsub::Subscriber<()>, BusError> {
    let key = key.clone();
    session
        .declare_subscriber("alive/*")
        .allowed_origin(zenoh::sample::Locality::Remote)
        .callback(move |s| {
            let wire = s.payload();
            if wire.len() > alive::LONGEST {
                shared.dropped.fetch_add(1, Ordering::SeqCst);
                return;
            }
            let wire = wire.to_bytes();
            match alive::admit(&key, run_id, own, s.key_expr().as_str(), &wire) {
                Ok(b) => shared.beats().heard(b),
                Err(_) => {
                    shared.refused_beats.fetch_add(1, Ordering::SeqCst);
                }
            }
        })
        .wait()
        .map_err(|e| BusError::Config(format!("zenoh heartbeat subscriber: {e}")))
}

/// How long a stopping bridge waits for zenoh to close its session.
const CLOSE_WAIT: Duration = Duration::from_secs(1);

/// The most bytes of frames from zenoh waiting for the bridge's publishing thread.
pub const IN_BYTES: usize = 16 << 20;

/// The longest frame (with its tag) that may come from zenoh on `t`: a fixed-size service's
/// slice, or, where slices grow, a sixteenth of the queue.
fn longest_from_zenoh(t: Topic, agents: usize) -> usize {
    let q = t.qos(agents);
    if q.grows {
        IN_BYTES / 16
    } else {
        q.initial_slice
    }
}

/// What a bridge's threads (its out node, its in-thread, its heart, zenoh's callbacks) share.
struct Shared {
    /// The out node is subscribed to everything that goes out: until then nothing comes in
    /// (an agent's hello brought in could be answered before the out node hears the answer).
    ready: AtomicBool,
    /// The bridge is stopping.
    stop: AtomicBool,
    /// Why the in-thread or the heart ended early (a host lost): the out node stops the
    /// bridge with it.
    failed: std::sync::Mutex<Option<String>>,
    /// The heartbeats: this bridge's nonces and the other domains' proofs.
    beats: std::sync::Mutex<alive::Beats>,
    /// Heartbeats from zenoh that were not the run's (their tag, run, kind or sender).
    refused_beats: AtomicU64,
    /// Bytes of frames from zenoh waiting for the publishing thread, and frames dropped.
    queued: std::sync::atomic::AtomicUsize,
    dropped: AtomicU64,
}

/// Sets `stop` when dropped.
struct Stopping(Arc<Shared>);

impl Drop for Stopping {
    fn drop(&mut self) {
        self.0.stop.store(true, Ordering::SeqCst);
    }
}

impl Shared {
    /// The state of domain `domain`'s bridge as it starts.
    fn new(domain: usize) -> Result<Shared, BusError> {
        Ok(Shared {
            ready: AtomicBool::new(false),
            stop: AtomicBool::new(false),
            failed: Default::default(),
            beats: std::sync::Mutex::new(alive::Beats::new(domain)?),
            refused_beats: AtomicU64::new(0),
            queued: Default::default(),
            dropped: AtomicU64::new(0),
        })
    }

    fn beats(&self) -> std::sync::MutexGuard<'_, alive::Beats> {
        self.beats.lock().unwrap_or_else(|p| p.into_inner())
    }
    /// The first failure stands.
    fn fail(&self, why: String) {
        self.failed
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get_or_insert(why);
    }
}

/// How often the heart wakes.
const HEART_TICK: Duration = Duration::from_millis(100);

/// The bridge's heart, on a thread of its own until `stop`: it beats on zenoh when a beat is
/// due and judges the other domains by their proofs, and a domain lost fails the bridge. Not
/// in the out node's loop: a put of data blocked by a congested link would stop the beats
/// there, and the block, once over, would be forgiven as a stop of the loop that judges
/// (issue 29). The heart's awake clock is its own ([`memas_bus::awake`]): the bridge stopped
/// (Ctrl-Z) finds no host lost when it continues.
struct Heart {
    session: zenoh::Session,
    key: RunKey,
    run_id: u64,
    domain: usize,
    /// The name of each domain's host, for the messages.
    host_names: Vec<String>,
}

impl Heart {
    /// Beat and judge on a thread of its own; a heart that panicked judges no host any more,
    /// and the bridge stops with it.
    fn spawn(self, shared: Arc<Shared>) -> std::thread::JoinHandle<()> {
        std::thread::spawn(move || {
            let beat = || self.run(&shared);
            if std::panic::catch_unwind(std::panic::AssertUnwindSafe(beat)).is_err() {
                shared.fail("the bridge's heartbeat thread panicked".into());
            }
        })
    }

    /// Beat and judge until `stop`, or until a domain is lost.
    fn run(&self, shared: &Shared) {
        memas_bus::awake::began();
        while !shared.stop.load(Ordering::SeqCst) {
            memas_bus::awake::woke(HEART_TICK);
            if let Err(why) = self.beat_and_judge(shared) {
                shared.fail(why);
                return;
            }
            std::thread::sleep(HEART_TICK);
        }
    }

    /// One wake of the heart: a beat if one is due, then the verdict on the other domains.
    fn beat_and_judge(&self, shared: &Shared) -> Result<(), String> {
        let beat = {
            let mut beats = shared.beats();
            match beats.due().then(|| beats.beat(&self.key, self.run_id)) {
                Some(b) => Some(b.map_err(|e| e.to_string())?),
                None => None,
            }
        };
        if let Some(wire) = beat {
            // dropped, never waited for, when the link is congested: a beat late by a lease is
            // a lost host either way; at a priority of its own, so it never queues behind a
            // data put blocked on a congested link (zenoh holds a lock per priority while a put
            // waits)
            self.session
                .put(alive::key(self.domain), wire)
                .priority(zenoh::qos::Priority::InteractiveHigh)
                .congestion_control(zenoh::qos::CongestionControl::Drop)
                .express(true)
                .allowed_destination(zenoh::sample::Locality::Remote)
                .wait()
                .map_err(|e| format!("zenoh put of a heartbeat: {e}"))?;
        }
        let lost = shared.beats().lost();
        match lost {
            Some((d, ago)) => {
                let host = self
                    .host_names
                    .get(d)
                    .map_or(format!("domain {d}"), |h| format!("host {h}"));
                Err(format!(
                    "the link to {host} is lost: its bridge has answered no heartbeat for {} s \
                     (the host gone, a network cut, or its bridge stopped)",
                    ago.as_secs()
                ))
            }
            None => Ok(()),
        }
    }
}

/// Publish what zenoh brings in, once the out node is ready and until `stop`, each frame
/// through the publisher of its sender; (frames published, frames refused).
#[allow(clippy::too_many_arguments)]
fn relay_in(
    cfg: &Config,
    run_id: &str,
    placement: &Placement,
    domain: usize,
    topics: &[Topic],
    key: RunKey,
    rx: mpsc::Receiver<(Topic, Vec<u8>)>,
    shared: &Shared,
) -> Result<(u64, u64), BusError> {
    let mut t = IpcTransport::new(
        cfg,
        run_id,
        &format!("bridge-{domain}-in"),
        placement.agents.len(),
        LoopTiming::bridge(),
        Membership::Member(key.clone()),
    )?;
    // each service's name (under every tag) and far senders, once
    let mut names = std::collections::HashMap::new();
    let mut far = BTreeSet::new();
    for &topic in topics {
        names.insert(topic, topic.name());
        for sender in placement.far_senders(topic, domain) {
            t.open_relay(topic, sender)?;
            far.insert((topic, sender));
        }
    }
    while !shared.ready.load(Ordering::SeqCst) && !shared.stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(1));
    }
    let (mut n, mut refused) = (0u64, 0u64);
    let mut log = memas_bus::refusals::Refusals::default();
    while !shared.stop.load(Ordering::SeqCst) {
        let Ok((topic, wire)) = rx.recv_timeout(Duration::from_millis(50)) else {
            continue;
        };
        shared.queued.fetch_sub(wire.len(), Ordering::SeqCst);
        // made with the run key, and from a process that publishes there from another domain
        // (a frame of this domain's own, sent back, would be a duplicate)
        let Some(name) = names.get(&topic) else {
            continue;
        };
        let admitted = key.open(name, &wire).map_err(|e| e.reason()).and_then(|f| {
            let sender = decode_header(f).map_err(|_| "header")?.sender;
            if far.contains(&(topic, sender)) {
                Ok((f, sender))
            } else {
                Err("sender")
            }
        });
        match admitted {
            Ok((frame, sender)) => {
                t.relay(topic, sender, frame)?;
                n += 1;
            }
            Err(why) => {
                refused += 1;
                if let Some(line) = log.refused(topic, why) {
                    tracing::warn!("bridge, from zenoh: {line}");
                }
            }
        }
    }
    Ok((n, refused))
}

/// The out direction as a node of the domain: every frame of a process of this domain on a
/// service that goes out is put on zenoh, tag and all.
struct RelayOut {
    label: String,
    topics: Vec<Topic>,
    placement: Placement,
    domain: usize,
    session: zenoh::Session,
    key: RunKey,
    sent: u64,
    error: Option<String>,
    shared: Arc<Shared>,
    refusals: memas_bus::refusals::Refusals,
}

impl Node for RelayOut {
    fn label(&self) -> String {
        self.label.clone()
    }
    fn subscriptions(&self) -> Vec<Topic> {
        self.topics.clone()
    }
    fn start(&mut self, _out: &mut Outbox) {
        self.shared.ready.store(true, Ordering::SeqCst);
    }
    fn on_frame(&mut self, topic: Topic, frame: &[u8], _out: &mut Outbox) {
        // brought in by this bridge (or not a frame at all: its receivers will say so)
        let Ok(h) = decode_header(frame) else {
            return;
        };
        if !self.placement.sender_in(h.sender, self.domain) {
            return;
        }
        let name = topic.name();
        let mut wire = Vec::new();
        self.key.seal_into(&name, frame, &mut wire);
        let put = self
            .session
            .put(name.as_str(), wire)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .express(true)
            .allowed_destination(zenoh::sample::Locality::Remote)
            .wait();
        match put {
            Ok(()) => self.sent += 1,
            Err(e) => self.error = Some(format!("zenoh put on {name}: {e}")),
        }
    }
    fn reject_frame(&mut self, topic: Topic, reason: &'static str) {
        if let Some(line) = self.refusals.refused(topic, reason) {
            tracing::warn!("bridge, a local frame: {line}");
        }
    }
    fn on_idle(&mut self, _idle: Duration, _out: &mut Outbox) -> Result<(), String> {
        if let Some(e) = &self.error {
            return Err(e.clone());
        }
        let failed = self
            .shared
            .failed
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        match failed {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
    fn status(&self) -> Option<(Topic, Vec<u8>)> {
        None
    }
    fn done(&self) -> bool {
        false
    }
}

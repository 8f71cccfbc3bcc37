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
//! ([`crate::auth`]), so a bridge admits from the network only frames made with the run key,
//! as every transport does, and a receiver checks the tag again. Samples are sent reliable,
//! express, with congestion control `Block` (lockstep bounds what is in flight, as on one
//! host). A bridge listens only on the endpoints it is given.
//!
//! **No echo.** zenoh would hand a session its own puts: a bridge hears only other sessions
//! (`Locality::Remote` both ways), and the out direction sends only frames whose sender runs in
//! its domain, so a frame crosses each border once — with both export and import of the
//! mission reports, an echo loop grew to 80 000 duplicates in a few missions before this.
//!
//! **Two directions, two threads.** Out: a node of the domain subscribed to the services that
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
//! `Block` means a slow peer slows the run; zenoh still closes a link that stays blocked past
//! its `wait_before_close`, and what it held is gone — the run then stops at the world's
//! deadline, which names the process and its host, never a silent difference.

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;

use zenoh::Wait;

use crate::auth::RunKey;
use crate::codec::decode_header;
use crate::ipc::{Config, IpcTransport, Membership};
use crate::messages::WORLD;
use crate::topic::Topic;
use crate::transport::{BusError, LoopTiming, Node, Outbox, Transport};

/// Where each process of a run runs: a domain index for the world and for every agent
/// (navigators first). Inspectors (`memas ps`, `top`) run beside the world.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Placement {
    pub world: usize,
    pub agents: Vec<usize>,
    pub navigators: usize,
}

/// The services a domain's bridge relays.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Crossing {
    /// Published in this domain, read in another.
    pub out: Vec<Topic>,
    /// Published in another domain, read in this one.
    pub into: Vec<Topic>,
}

impl Placement {
    /// Every process in one domain: a run of one host.
    pub fn one_domain(agents: usize, navigators: usize) -> Placement {
        Placement {
            world: 0,
            agents: vec![0; agents],
            navigators,
        }
    }

    pub fn domains(&self) -> usize {
        1 + self
            .agents
            .iter()
            .copied()
            .chain([self.world])
            .max()
            .unwrap_or(0)
    }

    /// The senders (agent indices, or [`WORLD`]) that publish on `t`, and the domains of its
    /// readers (DESIGN.md's process model; the topics' own comments in [`Topic`]).
    fn ends(&self, t: Topic) -> (Vec<u32>, BTreeSet<usize>) {
        let n = self.agents.len() as u32;
        let nav = self.navigators.min(self.agents.len()) as u32;
        let domain = |i: u32| self.agents.get(i as usize).copied();
        let navigator = |i: u32| (i < nav).then(|| domain(i)).flatten();
        let (publishers, readers): (Vec<u32>, Vec<usize>) = match t {
            Topic::Obs(i) => (vec![WORLD], domain(i).into_iter().collect()),
            Topic::Act(i) => (vec![i], vec![self.world]),
            Topic::DemoReq(i) | Topic::Demo(i) => {
                ((0..nav).collect(), navigator(i).into_iter().collect())
            }
            Topic::Status(i) => (vec![i], vec![self.world]),
            Topic::WorldStatus => (vec![WORLD], vec![self.world]),
            Topic::Reports => (
                (0..n).collect(),
                (0..nav).filter_map(domain).chain([self.world]).collect(),
            ),
            Topic::Control => (vec![WORLD], (0..n).filter_map(domain).collect()),
            Topic::Ptl => ((0..nav).collect(), (0..nav).filter_map(domain).collect()),
        };
        (publishers, readers.into_iter().collect())
    }

    /// The domain of a frame's sender (an agent index, or [`WORLD`]); `None` for no process of
    /// the run.
    fn domain_of(&self, sender: u32) -> Option<usize> {
        if sender == WORLD {
            return Some(self.world);
        }
        self.agents.get(sender as usize).copied()
    }

    /// The senders of `t` outside `domain`, whose frames its bridge brings in.
    pub fn far_senders(&self, t: Topic, domain: usize) -> Vec<u32> {
        let (publishers, _) = self.ends(t);
        publishers
            .into_iter()
            .filter(|&p| self.domain_of(p).is_some_and(|d| d != domain))
            .collect()
    }

    /// What the bridge of `domain` relays, each in [`Topic::all`]'s order.
    pub fn crossing(&self, domain: usize) -> Crossing {
        let mut c = Crossing::default();
        for t in Topic::all(self.agents.len()) {
            let (publishers, readers) = self.ends(t);
            let here = publishers.iter().any(|&p| self.sender_in(p, domain));
            if here && readers.iter().any(|&d| d != domain) {
                c.out.push(t);
            }
            if readers.contains(&domain) && !self.far_senders(t, domain).is_empty() {
                c.into.push(t);
            }
        }
        c
    }

    /// Is the sender of a frame's header (an agent index, or [`WORLD`]) in `domain`?
    fn sender_in(&self, sender: u32, domain: usize) -> bool {
        self.domain_of(sender) == Some(domain)
    }
}

/// The zenoh namespace of a run: every key of its bridges lives under it.
pub fn namespace(run_id: &str) -> String {
    format!("memas/{run_id}")
}

/// How a bridge meets the others of its run on zenoh.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Links {
    /// As a peer: it listens on `listen` and connects to `connect` (the hosts file's endpoints).
    Peer {
        listen: Vec<String>,
        connect: Vec<String>,
    },
    /// As a client of the zenoh routers at these endpoints ([`serve_router`]), which many runs
    /// may share: it listens nowhere.
    Router(Vec<String>),
}

/// A zenoh configuration for one bridge of run `run_id`: the file `base` (JSON5, every key
/// checked by zenoh; `None`: zenoh's defaults), the run's namespace, and how this bridge meets
/// the others ([`Links`]). Errors name the file or the endpoint.
pub fn zenoh_config(
    base: Option<&std::path::Path>,
    run_id: &str,
    links: &Links,
) -> Result<zenoh::Config, BusError> {
    let mut cfg = base_config(base)?;
    set_json5(&mut cfg, "namespace", format!("\"{}\"", namespace(run_id)))?;
    match links {
        Links::Peer { listen, connect } => {
            // always: zenoh's default would listen on every interface
            set_json5(&mut cfg, "listen/endpoints", serde_json_list(listen))?;
            if !connect.is_empty() {
                set_json5(&mut cfg, "connect/endpoints", serde_json_list(connect))?;
            }
        }
        Links::Router(routers) => {
            if routers.is_empty() {
                return Err(BusError::Config("no router endpoint".into()));
            }
            set_json5(&mut cfg, "mode", "\"client\"".into())?;
            set_json5(&mut cfg, "listen/endpoints", "[]".into())?;
            set_json5(&mut cfg, "connect/endpoints", serde_json_list(routers))?;
        }
    }
    Ok(cfg)
}

/// A zenoh router that the bridges of many runs can share (`[zenoh] router` in a hosts file):
/// every bridge connects to it as a client, and zenoh routes each run's keys, under the run's
/// own namespace, between that run's bridges only. It starts from the file `base` (its mode
/// set to `router`) and listens on `listen`; it runs until `stop` is set, then closes.
pub fn serve_router(
    base: Option<&std::path::Path>,
    listen: &[String],
    stop: &AtomicBool,
    on_up: impl FnOnce(&str),
) -> Result<(), BusError> {
    if listen.is_empty() {
        return Err(BusError::Config(
            "a router listens on at least one endpoint (--listen tcp/HOST:PORT)".into(),
        ));
    }
    let mut cfg = base_config(base)?;
    set_json5(&mut cfg, "mode", "\"router\"".into())?;
    set_json5(&mut cfg, "listen/endpoints", serde_json_list(listen))?;
    let session = zenoh::open(cfg)
        .wait()
        .map_err(|e| BusError::Config(format!("zenoh router on {listen:?}: {e}")))?;
    on_up(&session.zid().to_string());
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(50));
    }
    session
        .close()
        .wait()
        .map_err(|e| BusError::Config(format!("zenoh router close: {e}")))
}

/// The zenoh configuration in the file `base` (JSON5, every key checked by zenoh; the error
/// names the file), or zenoh's defaults.
fn base_config(base: Option<&std::path::Path>) -> Result<zenoh::Config, BusError> {
    match base {
        Some(p) => zenoh::Config::from_file(p)
            .map_err(|e| BusError::Config(format!("{}: {e}", p.display()))),
        None => Ok(zenoh::Config::default()),
    }
}

/// Set `key` of `cfg` to the JSON5 value `v`; the error names both.
fn set_json5(cfg: &mut zenoh::Config, key: &str, v: String) -> Result<(), BusError> {
    cfg.insert_json5(key, &v)
        .map_err(|e| BusError::Config(format!("zenoh {key} = {v}: {e}")))
}

/// `["a","b"]` for endpoints (which hold no quote or backslash: checked).
fn serde_json_list(v: &[String]) -> String {
    let quoted: Vec<String> = v
        .iter()
        .map(|s| format!("\"{}\"", s.replace(['"', '\\'], "")))
        .collect();
    format!("[{}]", quoted.join(","))
}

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
    let session = zenoh::open(spec.zenoh)
        .wait()
        .map_err(|e| BusError::Config(format!("zenoh session: {e}")))?;
    tracing::info!(
        "bridge of domain {}: out {:?}, in {:?}, zenoh id {}",
        spec.domain,
        crossing.out.iter().map(Topic::name).collect::<Vec<_>>(),
        crossing.into.iter().map(Topic::name).collect::<Vec<_>>(),
        session.zid()
    );
    // in: zenoh's callback threads hand each arrival, in order, to the publishing thread,
    // through a queue bounded in bytes: a frame longer than its service allows is dropped
    // before it is copied, and past IN_BYTES waiting every arrival is dropped, each counted
    // (issue 29: the channel was unbounded and filled before any check)
    let (tx, rx) = mpsc::channel::<(Topic, Vec<u8>)>();
    let shared = Arc::new(Shared::default());
    let names: Vec<(String, Topic, usize)> = crossing
        .into
        .iter()
        .map(|t| (t.name(), *t, longest_from_zenoh(*t, agents)))
        .collect();
    // only other sessions' samples: this bridge's own puts are not brought back in
    let _sub = {
        let shared = shared.clone();
        session
            .declare_subscriber("sim/**")
            .allowed_origin(zenoh::sample::Locality::Remote)
            .callback(move |s| {
                let k = s.key_expr().as_str();
                let Some((_, t, longest)) = names.iter().find(|(n, ..)| n == k) else {
                    return;
                };
                let len = s.payload().len();
                if len > *longest || shared.queued.fetch_add(len, Ordering::SeqCst) + len > IN_BYTES
                {
                    if len <= *longest {
                        shared.queued.fetch_sub(len, Ordering::SeqCst);
                    }
                    shared.dropped.fetch_add(1, Ordering::SeqCst);
                    return;
                }
                let _ = tx.send((*t, s.payload().to_bytes().into_owned()));
            })
            .wait()
            .map_err(|e| BusError::Config(format!("zenoh subscriber: {e}")))?
    };
    // liveliness: each bridge holds a token while its session lives; zenoh drops it when the
    // session ends or its link's lease runs out (a host gone, a network cut), and every other
    // bridge hears it go — a lost host is seen within the lease, whatever the world's deadline
    let _token = session
        .liveliness()
        .declare_token(alive_key(spec.domain, &session.zid().to_string()))
        .wait()
        .map_err(|e| BusError::Config(format!("zenoh liveliness token: {e}")))?;
    let _alive = {
        let (shared, own) = (shared.clone(), spec.domain);
        session
            .liveliness()
            .declare_subscriber("alive/*/*")
            .history(true)
            .callback(move |s| {
                if let Some((d, zid)) = parse_alive(s.key_expr().as_str()) {
                    if d != own {
                        let up = s.kind() == zenoh::sample::SampleKind::Put;
                        let mut peers = shared.peers.lock().unwrap_or_else(|p| p.into_inner());
                        peers.saw(d, zid, up);
                    }
                }
            })
            .wait()
            .map_err(|e| BusError::Config(format!("zenoh liveliness subscriber: {e}")))?
    };
    let into = {
        let (cfg, key, shared) = (cfg.clone(), key.clone(), shared.clone());
        let (run_id, placement, domain) =
            (spec.run_id.clone(), spec.placement.clone(), spec.domain);
        let topics = crossing.into.clone();
        std::thread::spawn(move || {
            let r = relay_in(&cfg, &run_id, &placement, domain, &topics, key, rx, &shared);
            if let Err(e) = &r {
                *shared.failed.lock().unwrap_or_else(|p| p.into_inner()) = Some(e.to_string());
            }
            r
        })
    };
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
        host_names: spec.host_names.clone(),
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
    let (into, refused) = into
        .join()
        .map_err(|_| BusError::Node("the bridge's in-thread panicked".into()))??;
    if let Some(e) = out.error {
        return Err(BusError::Node(e));
    }
    end?;
    let dropped = shared.dropped.load(Ordering::SeqCst);
    tracing::info!(
        "bridge of domain {} stopped: {} frames out, {into} in, {refused} refused, {dropped} \
         dropped from zenoh (too long, or the queue full)",
        spec.domain,
        out.sent
    );
    Ok(Relayed {
        out: out.sent,
        into,
        refused,
        dropped,
    })
}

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

/// What a bridge's two threads share.
#[derive(Default)]
struct Shared {
    /// The out node is subscribed to everything that goes out: until then nothing comes in
    /// (an agent's hello brought in could be answered before the out node hears the answer).
    ready: AtomicBool,
    /// The bridge is stopping.
    stop: AtomicBool,
    /// Why the in-thread ended early: the out node stops the bridge with it.
    failed: std::sync::Mutex<Option<String>>,
    /// The liveliness of the other domains' bridges.
    peers: std::sync::Mutex<Peers>,
    /// Bytes of frames from zenoh waiting for the publishing thread, and frames dropped.
    queued: std::sync::atomic::AtomicUsize,
    dropped: std::sync::atomic::AtomicU64,
}

/// The other domains' bridges as liveliness tells them: the sessions of each domain whose
/// token lives, and since when a domain that had one has none. A domain's token is per
/// session (`alive/<domain>/<zenoh id>`), so the token of a bridge gone before a restart,
/// which a router may hold until its lease runs out, is not taken for the new one's.
#[derive(Default)]
struct Peers {
    live: std::collections::HashMap<usize, BTreeSet<String>>,
    gone_since: std::collections::HashMap<usize, std::time::Instant>,
}

impl Peers {
    /// A token of domain `d`'s session `zid` came (`up`) or went.
    fn saw(&mut self, d: usize, zid: &str, up: bool) {
        let live = self.live.entry(d).or_default();
        if up {
            live.insert(zid.to_string());
            self.gone_since.remove(&d);
        } else if live.remove(zid) && live.is_empty() {
            self.gone_since.insert(d, std::time::Instant::now());
        }
    }

    /// A domain whose bridges have all been gone for longer than `grace`, and for how long.
    fn lost(&self, grace: Duration) -> Option<(usize, Duration)> {
        self.gone_since
            .iter()
            .map(|(&d, t)| (d, t.elapsed()))
            .find(|(_, e)| *e > grace)
    }
}

/// How long a bridge waits, once another domain's bridge has left zenoh, for its own stop:
/// at a run's end every bridge is stopped at once, and one may leave a moment before the
/// others are told.
const LOST_GRACE: Duration = Duration::from_secs(3);

/// The key of the liveliness token of domain `d`'s bridge with zenoh session `zid` (under the
/// run's namespace).
fn alive_key(d: usize, zid: &str) -> String {
    format!("alive/{d}/{zid}")
}

/// The domain and session of a liveliness token's key.
fn parse_alive(key: &str) -> Option<(usize, &str)> {
    let mut parts = key.rsplitn(3, '/');
    let zid = parts.next()?;
    let d = parts.next()?.parse().ok()?;
    Some((d, zid))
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
        LoopTiming::default(),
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
    let mut log = crate::refusals::Refusals::default();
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
    host_names: Vec<String>,
    refusals: crate::refusals::Refusals,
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
        let mut wire = frame.to_vec();
        wire.extend_from_slice(&self.key.tag(&name, frame));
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
        if let Some(e) = failed {
            return Err(format!("the bridge's in-thread: {e}"));
        }
        let lost = self
            .shared
            .peers
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .lost(LOST_GRACE);
        match lost {
            Some((d, ago)) => {
                let host = self
                    .host_names
                    .get(d)
                    .map_or(format!("domain {d}"), |h| format!("host {h}"));
                Err(format!(
                    "the link to {host} is lost: its bridge left zenoh (its session ended, or \
                     its link's lease ran out) {} s ago",
                    ago.as_secs()
                ))
            }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_domain_is_lost_only_when_every_session_of_it_has_gone() {
        let mut p = Peers::default();
        p.saw(1, "old", true);
        p.saw(1, "new", true);
        // a restart: the old bridge's token goes, the new one's stays
        p.saw(1, "old", false);
        assert_eq!(p.lost(Duration::ZERO), None);
        p.saw(1, "new", false);
        std::thread::sleep(Duration::from_millis(2));
        assert_eq!(p.lost(Duration::ZERO).map(|(d, _)| d), Some(1));
        assert_eq!(p.lost(Duration::from_secs(60)), None, "within the grace");
        // and back before the grace ran out
        p.saw(1, "again", true);
        assert_eq!(p.lost(Duration::ZERO), None);
        // a token never seen going is nothing
        p.saw(2, "x", false);
        assert_eq!(p.lost(Duration::ZERO), None);
        assert_eq!(parse_alive("alive/3/abc"), Some((3, "abc")));
        assert_eq!(parse_alive("alive/x/abc"), None);
    }

    #[test]
    fn one_domain_crosses_nothing() {
        let p = Placement::one_domain(6, 3);
        assert_eq!(p.crossing(0), Crossing::default());
        assert_eq!(p.domains(), 1);
    }

    #[test]
    fn predators_apart_cross_their_own_services_and_the_shared_ones() {
        // the world and three navigators in domain 0, three predators in domain 1
        let p = Placement {
            world: 0,
            agents: vec![0, 0, 0, 1, 1, 1],
            navigators: 3,
        };
        let a = p.crossing(0);
        let b = p.crossing(1);
        for i in 3..6 {
            assert!(a.out.contains(&Topic::Obs(i)) && b.into.contains(&Topic::Obs(i)));
            assert!(b.out.contains(&Topic::Act(i)) && a.into.contains(&Topic::Act(i)));
            assert!(b.out.contains(&Topic::Status(i)));
        }
        for i in 3..6 {
            assert!(
                !a.out.contains(&Topic::Demo(i)),
                "a predator takes no demonstration"
            );
            assert!(!a.out.contains(&Topic::DemoReq(i)));
        }
        for i in 0..3 {
            assert!(
                !a.out.contains(&Topic::Obs(i)),
                "a navigator's own stay home"
            );
            assert!(!a.out.contains(&Topic::Demo(i)) && !b.into.contains(&Topic::Demo(i)));
        }
        assert!(a.out.contains(&Topic::Control) && b.into.contains(&Topic::Control));
        // predators report to the world and the navigators; nobody in domain 1 reads reports
        assert!(b.out.contains(&Topic::Reports) && a.into.contains(&Topic::Reports));
        assert!(!a.out.contains(&Topic::Reports));
        assert!(!a.out.contains(&Topic::Ptl) && !b.out.contains(&Topic::Ptl));
    }

    #[test]
    fn a_frame_goes_out_only_from_its_senders_domain() {
        let p = Placement {
            world: 0,
            agents: vec![0, 1],
            navigators: 2,
        };
        assert!(p.sender_in(WORLD, 0) && !p.sender_in(WORLD, 1));
        assert!(p.sender_in(1, 1) && !p.sender_in(1, 0));
        assert!(!p.sender_in(7, 0) && !p.sender_in(7, 1), "no such agent");
    }

    #[test]
    fn each_far_sender_of_a_service_gets_a_publisher_of_its_own() {
        // navigators 0 and 1 in domain 0 with the world, navigator 2 and two predators in 1
        let p = Placement {
            world: 0,
            agents: vec![0, 0, 1, 1, 1],
            navigators: 3,
        };
        assert_eq!(p.far_senders(Topic::Reports, 0), vec![2, 3, 4]);
        assert_eq!(p.far_senders(Topic::Reports, 1), vec![0, 1]);
        assert_eq!(p.far_senders(Topic::DemoReq(2), 1), vec![0, 1]);
        assert_eq!(p.far_senders(Topic::Obs(3), 1), vec![WORLD]);
        assert_eq!(p.far_senders(Topic::Act(3), 0), vec![3]);
        assert!(p.far_senders(Topic::Act(0), 0).is_empty());
    }

    #[test]
    fn the_namespace_and_endpoints_go_into_the_zenoh_config() {
        let peer = |listen: &[&str], connect: &[&str]| Links::Peer {
            listen: listen.iter().map(|s| s.to_string()).collect(),
            connect: connect.iter().map(|s| s.to_string()).collect(),
        };
        let c = zenoh_config(None, "0123456789ab", &peer(&["tcp/127.0.0.1:7447"], &[])).unwrap();
        let text = format!("{c}");
        assert!(text.contains("memas/0123456789ab"), "{text}");
        assert!(text.contains("tcp/127.0.0.1:7447"), "{text}");
        let e = zenoh_config(None, "r", &peer(&[], &["no endpoint"])).unwrap_err();
        assert!(e.to_string().contains("connect/endpoints"), "{e}");
        let c = zenoh_config(None, "r", &Links::Router(vec!["tcp/127.0.0.1:7447".into()]))
            .unwrap()
            .to_string();
        assert!(
            c.contains("client") && c.contains("tcp/127.0.0.1:7447"),
            "{c}"
        );
    }

    #[test]
    fn the_shipped_zenoh_file_loads_and_a_misspelt_key_is_named() {
        let shipped =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../broker-config/zenoh.json5");
        let none = Links::Peer {
            listen: vec![],
            connect: vec![],
        };
        zenoh_config(Some(&shipped), "0123456789ab", &none).unwrap();
        let bad = std::env::temp_dir().join(format!("memas-zenoh-{}.json5", std::process::id()));
        std::fs::write(
            &bad,
            "{ mode: \"peer\", scoutng: { multicast: { enabled: false } } }",
        )
        .unwrap();
        let e = zenoh_config(Some(&bad), "r", &none)
            .unwrap_err()
            .to_string();
        let _ = std::fs::remove_file(&bad);
        assert!(e.contains("scoutng") && e.contains("memas-zenoh-"), "{e}");
    }
}

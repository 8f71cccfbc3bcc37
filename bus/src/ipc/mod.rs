//! The iceoryx2 transport (the product): every topic is a `[u8]` publish–subscribe service
//! paired with a same-named event service; a node blocks in a WaitSet on the listeners of its
//! subscriptions, with a tick so that deadlines are measured by a clock (a wake-up that drains
//! nothing is not a timeout; spec/iceoryx2-0.10.md §2.3).

use std::collections::HashMap;
use std::time::Duration;

/// The iceoryx2 configuration type, for crates that must not name iceoryx2.
pub use iceoryx2::config::Config;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};

pub mod door;
#[cfg(feature = "faults")]
mod faults;
mod inspect;
mod receive;

pub use inspect::{Latest, Ports, DRAIN_CAP};
pub use receive::{WAKE_BYTES, WAKE_FRAMES, WAKE_LONG};

use crate::auth::RunKey;
use crate::topic::Topic;
use crate::transport::{BusError, LoopTiming, Outbox};
use door::Bells;

/// What a process is to a run's frames (crate::auth).
#[derive(Debug, Clone)]
pub enum Membership {
    /// A process of the run: it tags every frame it publishes with the run key and hears only
    /// frames whose tag verifies.
    Member(RunKey),
    /// An inspector (`memas ps`, `top`, a test following a run): it reads the latest frames of
    /// services ([`IpcTransport::watch`]) and cannot publish.
    Observer,
}

type PubSub =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], ()>;
type Event = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;
/// A lazily opened publisher with the notifier of its paired event service and the service's
/// name (under every tag).
type Sender = (
    Publisher<ipc::Service, [u8], ()>,
    Notifier<ipc::Service>,
    String,
);
type Receiver = Subscriber<ipc::Service, [u8], ()>;

pub(crate) fn ipc_err(what: &str, e: impl std::fmt::Debug) -> BusError {
    BusError::Ipc(format!("{what}: {e:?}"))
}

pub use crate::ipc_config::{
    config_toml, domain_prefix, list_nodes, load_config, load_domain_config, load_run_config,
    prefix_of, root_path, set_prefix, validate_config_text, NodeInfo,
};

/// One process's iceoryx2 endpoint.
pub struct IpcTransport {
    node: iceoryx2::node::Node<ipc::Service>,
    agents: usize,
    timing: LoopTiming,
    /// Services kept open for the whole run (a service vanishes with its last owner).
    services: HashMap<Topic, (PubSub, Event)>,
    pubs: HashMap<Topic, Sender>,
    /// Publishers of long frames, for fault tests (`faults.rs`).
    #[cfg(feature = "faults")]
    long: HashMap<Topic, Sender>,
    /// A bridge's publishers, one per service and far sender ([`IpcTransport::open_relay`]).
    relays: HashMap<(Topic, u32), Sender>,
    /// Every service carries the run id and protocol version as attributes; a service is
    /// opened only with the same, so a process of another run cannot join this one's
    /// services even with its prefix.
    attributes: AttributeVerifier,
    membership: Membership,
    /// A frame and its tag, assembled before a send.
    wire: Vec<u8>,
    /// The doorbells this process rings after each notifying send, when the run's processes
    /// wait on doorbells ([`LoopTiming::doorbell`]; `door.rs`).
    bells: Option<Bells>,
    /// The run's iceoryx2 prefix, which names its doorbells.
    prefix: String,
}

/// The attribute keys of a run's services.
pub const RUN_ATTRIBUTE: &str = "memas-run";
pub const PROTOCOL_ATTRIBUTE: &str = "memas-protocol";

/// The largest event id of a run's event services: the protocol notifies only with id 0.
pub const EVENT_ID_MAX: usize = 0;

fn run_attributes(run_id: &str) -> Result<AttributeVerifier, BusError> {
    let kv = |k: &str, v: &str| -> Result<(AttributeKey, AttributeValue), BusError> {
        Ok((
            k.try_into().map_err(|e| ipc_err("attribute key", e))?,
            v.try_into().map_err(|e| ipc_err("attribute value", e))?,
        ))
    };
    let (rk, rv) = kv(RUN_ATTRIBUTE, run_id)?;
    let (pk, pv) = kv(
        PROTOCOL_ATTRIBUTE,
        &crate::codec::PROTOCOL_VERSION.to_string(),
    )?;
    AttributeVerifier::new()
        .require(&rk, &rv)
        .and_then(|v| v.require(&pk, &pv))
        .map_err(|e| ipc_err("attributes", e))
}

impl IpcTransport {
    /// A node named `label` in the run of `cfg`, for a run with `agents` agents.
    pub fn new(
        cfg: &Config,
        run_id: &str,
        label: &str,
        agents: usize,
        timing: LoopTiming,
        membership: Membership,
    ) -> Result<Self, BusError> {
        let attributes = run_attributes(run_id)?;
        let name = NodeName::new(label).map_err(|e| ipc_err("node name", e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(cfg)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| ipc_err("node", e))?;
        let prefix = String::from_utf8_lossy(cfg.global.prefix.as_bytes()).to_string();
        let bells = (timing.doorbell && matches!(membership, Membership::Member(_)))
            .then(|| Bells::new(&prefix, agents));
        Ok(IpcTransport {
            node,
            agents,
            timing,
            services: HashMap::new(),
            pubs: HashMap::new(),
            #[cfg(feature = "faults")]
            long: HashMap::new(),
            relays: HashMap::new(),
            attributes,
            membership,
            wire: Vec::new(),
            bells,
            prefix,
        })
    }

    /// Open (or create, with the QoS of [`Topic::qos`]) the service pair of `t`. Transient
    /// states during another process's creation or cleanup are retried.
    fn service(&mut self, t: Topic) -> Result<&(PubSub, Event), BusError> {
        if !self.services.contains_key(&t) {
            let q = t.qos(self.agents);
            let name = ServiceName::new(&t.name()).map_err(|e| ipc_err("service name", e))?;
            let mut last = String::new();
            for attempt in 0..50 {
                if attempt > 0 {
                    std::thread::sleep(Duration::from_millis(10));
                }
                let ps = self
                    .node
                    .service_builder(&name)
                    .publish_subscribe::<[u8]>()
                    .max_publishers(q.max_publishers)
                    .max_subscribers(q.max_subscribers)
                    .max_nodes(q.max_nodes)
                    .subscriber_max_buffer_size(q.buffer)
                    .subscriber_max_borrowed_samples(2)
                    .history_size(q.history)
                    .enable_safe_overflow(true)
                    .open_or_create_with_attributes(&self.attributes);
                let ps = match ps {
                    Ok(p) => p,
                    Err(e) => {
                        use iceoryx2::service::builder::publish_subscribe::{
                            PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
                        };
                        last = format!("{e:?}");
                        // another run's service (or another protocol): retrying cannot help
                        if matches!(
                            e,
                            PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                                PublishSubscribeOpenError::IncompatibleAttributes
                            )
                        ) {
                            break;
                        }
                        continue;
                    }
                };
                let ev = self
                    .node
                    .service_builder(&name)
                    .event()
                    // every notification is the default event id 0: a listener's wait drains
                    // a counter per possible id (256 atomic swaps at iceoryx2's default of
                    // 255), so one id makes each drain one swap
                    .event_id_max_value(EVENT_ID_MAX)
                    .max_notifiers(q.max_publishers)
                    .max_listeners(q.max_subscribers)
                    .max_nodes(q.max_nodes)
                    .open_or_create_with_attributes(&self.attributes);
                match ev {
                    Ok(ev) => {
                        self.services.insert(t, (ps, ev));
                        break;
                    }
                    Err(e) => last = format!("{e:?}"),
                }
            }
            if !self.services.contains_key(&t) {
                return Err(BusError::Ipc(format!("service {}: {last}", t.name())));
            }
        }
        Ok(&self.services[&t])
    }

    /// Create every service of the run with its QoS (the world does this first, so that no
    /// agent fixes a service's QoS).
    pub fn create_all(&mut self) -> Result<(), BusError> {
        for t in Topic::all(self.agents) {
            self.service(t)?;
        }
        Ok(())
    }

    fn open_publisher(&mut self, t: Topic) -> Result<(), BusError> {
        if !self.pubs.contains_key(&t) {
            let s = self.new_sender(t)?;
            self.pubs.insert(t, s);
        }
        Ok(())
    }

    /// A publisher of `t` with its QoS, and its notifier.
    fn new_sender(&mut self, t: Topic) -> Result<Sender, BusError> {
        let q = t.qos(self.agents);
        let strategy = if q.grows {
            AllocationStrategy::PowerOfTwo
        } else {
            AllocationStrategy::Static
        };
        self.sender_with(t, q.initial_slice, strategy)
    }

    /// A publisher of `t` whose slices start at `slice` bytes, and its notifier.
    fn sender_with(
        &mut self,
        t: Topic,
        slice: usize,
        strategy: AllocationStrategy,
    ) -> Result<Sender, BusError> {
        let (ps, ev) = self.service(t)?;
        let p = ps
            .publisher_builder()
            .initial_max_slice_len(slice)
            .allocation_strategy(strategy)
            .max_loaned_samples(2)
            .create()
            .map_err(|e| ipc_err("publisher", e))?;
        let n = ev
            .notifier_builder()
            .create()
            .map_err(|e| ipc_err("notifier", e))?;
        Ok((p, n, t.name()))
    }

    /// Open a publisher of `t` for the frames of `sender`, a process of another domain (a
    /// bridge, the crate memas-bridge): one per far sender, so that each keeps the queue to every reader
    /// it has on its own host — one publisher for all would share one queue of
    /// [`Topic::qos`]'s `buffer`, which overflows (safely: the oldest frame lost) when more far
    /// senders than that send at once.
    pub fn open_relay(&mut self, t: Topic, sender: u32) -> Result<(), BusError> {
        if !self.relays.contains_key(&(t, sender)) {
            let s = self.new_sender(t)?;
            self.relays.insert((t, sender), s);
        }
        Ok(())
    }

    /// Publish `frame` of far process `sender` on `t` with this process's tag, through its
    /// publisher ([`IpcTransport::open_relay`], which must have been called).
    pub fn relay(&mut self, t: Topic, sender: u32, frame: &[u8]) -> Result<usize, BusError> {
        let (Membership::Member(key), Some(s)) = (&self.membership, self.relays.get(&(t, sender)))
        else {
            return Err(BusError::Config(format!(
                "no relay of {} for sender {sender}",
                t.name()
            )));
        };
        key.seal_into(&s.2, frame, &mut self.wire);
        send_on(s, t, &self.wire, true, &mut self.bells)
    }

    /// Publish `frame` on `t` with its tag, and notify; returns the number of subscribers
    /// reached.
    fn publish(&mut self, t: Topic, frame: &[u8]) -> Result<usize, BusError> {
        self.publish_as(t, frame, true)
    }

    /// [`IpcTransport::publish`], notifying only if `notify`.
    fn publish_as(&mut self, t: Topic, frame: &[u8], notify: bool) -> Result<usize, BusError> {
        if matches!(self.membership, Membership::Observer) {
            return Err(BusError::Config(format!(
                "an inspector publishes nothing (on {})",
                t.name()
            )));
        }
        self.open_publisher(t)?;
        let (Membership::Member(key), sender) = (&self.membership, &self.pubs[&t]) else {
            unreachable!("checked above");
        };
        key.seal_into(&sender.2, frame, &mut self.wire);
        send_on(sender, t, &self.wire, notify, &mut self.bells)
    }

    /// Publish one frame on `t` outside a node's loop, tagged with this process's key, and
    /// notify (an agent's signs of life while it sets up, [`crate::process::setting_up`]);
    /// returns the number of subscribers reached.
    pub fn send(&mut self, t: Topic, frame: &[u8]) -> Result<usize, BusError> {
        self.publish(t, frame)
    }

    fn flush(&mut self, out: &mut Outbox) -> Result<(), BusError> {
        for (t, f, quiet) in out.take_marked() {
            self.publish_as(t, &f, !(quiet && self.timing.quiet))?;
        }
        for t in out.take_wakes() {
            // without quiet frames, the frames themselves woke their readers
            if self.timing.quiet {
                self.open_publisher(t)?;
                self.pubs[&t].1.notify().map_err(|e| ipc_err("notify", e))?;
                tell_doors(&mut self.bells, t, true);
            }
        }
        Ok(())
    }

    pub fn config(&self) -> &Config {
        self.node.config()
    }
}

/// Tell the doorbells of `t`'s readers of a frame sent on it, if the run's processes wait on
/// doorbells: rung if the frame was notified, marked if it went quiet (`door.rs`).
fn tell_doors(bells: &mut Option<Bells>, t: Topic, notified: bool) {
    match bells {
        Some(b) if notified => b.ring(t),
        Some(b) => b.mark(t),
        None => {}
    }
}

/// Send `wire` as it is on `sender`'s service `t` and, if `notify`, notify its listeners; tell
/// the doorbells of its readers either way ([`tell_doors`]). Returns the number of
/// subscribers reached. Every frame a process publishes goes through here.
fn send_on(
    sender: &Sender,
    t: Topic,
    wire: &[u8],
    notify: bool,
    bells: &mut Option<Bells>,
) -> Result<usize, BusError> {
    let (p, n, _) = sender;
    let s = p
        .loan_slice_uninit(wire.len())
        .map_err(|e| ipc_err("loan", e))?;
    let reached = s
        .write_from_slice(wire)
        .send()
        .map_err(|e| ipc_err("send", e))?;
    if notify {
        n.notify().map_err(|e| ipc_err("notify", e))?;
    }
    tell_doors(bells, t, notify);
    Ok(reached)
}

#[cfg(test)]
mod node_id_counter;
#[cfg(test)]
mod tests;

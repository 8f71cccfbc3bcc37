//! An inspector's side of the transport (`memas ps`, `top`, `echo`, `hz`, the tap, a test
//! following a run): subscribers on a run's services that read frames without their tags,
//! unchecked (an inspector holds no key: docs/reliability.md), take at most [`DRAIN_CAP`] a
//! service a call, and never create a service or publish.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use super::{IpcTransport, PubSub, Receiver};
use crate::topic::Topic;

/// Subscribers kept on some services, each holding the latest frame it has seen
/// ([`IpcTransport::watch`]).
pub struct Latest {
    /// Each with its service's port factory, which keeps the service open.
    subs: Vec<(Topic, PubSub, Receiver)>,
    latest: HashMap<Topic, Vec<u8>>,
    /// The id of the inspector's own node, whose subscribers [`Latest::ports`] leaves out.
    own: String,
    /// Keep each frame as it came, with its tag ([`IpcTransport::watch_wire`]).
    wire: bool,
}

/// The most frames [`Latest::drain`] takes from one service in one call.
pub const DRAIN_CAP: usize = 4096;

impl Latest {
    /// Take what has arrived; the latest frame of every service that has sent one.
    pub fn poll(&mut self) -> &HashMap<Topic, Vec<u8>> {
        for (t, _, s) in &self.subs {
            // at most DRAIN_CAP a call, as `drain`: a spray cannot hold `memas ps` here
            for _ in 0..DRAIN_CAP {
                let Ok(Some(sample)) = s.receive() else {
                    break;
                };
                // unchecked: an inspector holds no key (docs/reliability.md)
                if self.wire {
                    self.latest.insert(*t, sample.payload().to_vec());
                } else if let Some((frame, _tag)) = crate::auth::split(sample.payload()) {
                    self.latest.insert(*t, frame.to_vec());
                }
            }
        }
        &self.latest
    }

    /// The frames that have arrived since the last call, in arrival order per service
    /// (without tags unless the subscribers keep the wire form): at most [`DRAIN_CAP`] per
    /// service, so that a service published faster than it is read (a spray) cannot hold the
    /// caller in one call; the rest waits for the next.
    pub fn drain(&mut self) -> Vec<(Topic, Vec<u8>)> {
        let mut out = Vec::new();
        for (t, _, s) in &self.subs {
            for _ in 0..DRAIN_CAP {
                let Ok(Some(sample)) = s.receive() else {
                    break;
                };
                let f = if self.wire {
                    Some(sample.payload())
                } else {
                    crate::auth::split(sample.payload()).map(|(frame, _)| frame)
                };
                if let Some(f) = f {
                    out.push((*t, f.to_vec()));
                }
            }
        }
        for (t, f) in &out {
            self.latest.insert(*t, f.clone());
        }
        out
    }

    /// How many of the asked-for services exist and are watched.
    pub fn watched(&self) -> usize {
        self.subs.len()
    }

    /// Who is on each watched service now: the ids of the nodes of its publishers and of its
    /// subscribers (as [`list_nodes`](crate::ipc::list_nodes) names them), one per port,
    /// this inspector's own subscriber left out.
    pub fn ports(&self) -> Vec<Ports> {
        self.subs
            .iter()
            .map(|(t, ps, _)| {
                let d = ps.dynamic_config();
                let mut p = Ports {
                    topic: *t,
                    publishers: Vec::new(),
                    subscribers: Vec::new(),
                };
                d.list_publishers(|x| {
                    p.publishers.push(x.node_id.to_string());
                    CallbackProgression::Continue
                });
                d.list_subscribers(|x| {
                    let id = x.node_id.to_string();
                    if id != self.own {
                        p.subscribers.push(id);
                    }
                    CallbackProgression::Continue
                });
                p
            })
            .collect()
    }
}

/// The ports on one service ([`Latest::ports`]): by node id, one entry per port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ports {
    pub topic: Topic,
    pub publishers: Vec<String>,
    pub subscribers: Vec<String>,
}

impl IpcTransport {
    /// Read the latest frame of each existing service in `topics` (status services keep one
    /// sample of history), waiting up to `wait` for publishers to deliver it. Services that do
    /// not exist are skipped and never created.
    pub fn peek(&mut self, topics: &[Topic], wait: Duration) -> Vec<(Topic, Vec<u8>)> {
        let mut w = self.watch(topics);
        let t0 = Instant::now();
        while t0.elapsed() < wait && w.poll().len() < w.watched() {
            std::thread::sleep(Duration::from_millis(20));
        }
        let mut v: Vec<(Topic, Vec<u8>)> = w.latest.into_iter().collect();
        v.sort_by_key(|(t, _)| *t);
        v
    }

    /// Keep a subscriber on each existing service in `topics` (skipping, never creating, the
    /// others), for reading their latest frames again and again (an inspector or a test
    /// following a live run's status services).
    pub fn watch(&mut self, topics: &[Topic]) -> Latest {
        self.latest_of(topics, 1, false)
    }

    /// Subscribers on `topics` with the largest queue each service allows, for inspectors
    /// that read every frame (`memas echo`, `memas hz`) with [`Latest::drain`]; frames come
    /// without their tags, unchecked. A slow reader loses its oldest frames (the services
    /// overflow safely), it never holds up the run.
    pub fn tap(&mut self, topics: &[Topic]) -> Latest {
        self.subscribers(topics, 0, false, None)
    }

    /// Subscribers on `topics` asking for `history` past samples (at most the service's),
    /// keeping frames with their tags if `wire`.
    pub(super) fn latest_of(&mut self, topics: &[Topic], history: usize, wire: bool) -> Latest {
        self.subscribers(topics, history, wire, Some(1))
    }

    /// Subscribers on `topics` with a queue of `buffer` frames (`None`: the service's most).
    fn subscribers(
        &mut self,
        topics: &[Topic],
        history: usize,
        wire: bool,
        buffer: Option<usize>,
    ) -> Latest {
        let mut subs = Vec::new();
        for &t in topics {
            let Ok(name) = ServiceName::new(&t.name()) else {
                continue;
            };
            let Ok(ps) = self
                .node
                .service_builder(&name)
                .publish_subscribe::<[u8]>()
                .open_with_attributes(&self.attributes)
            else {
                continue;
            };
            let most = ps.static_config().subscriber_max_buffer_size();
            let Ok(s) = ps
                .subscriber_builder()
                .history_request(history)
                .buffer_size(buffer.unwrap_or(most).min(most))
                .create()
            else {
                continue;
            };
            subs.push((t, ps, s));
        }
        Latest {
            subs,
            latest: HashMap::new(),
            own: self.node.id().to_string(),
            wire,
        }
    }
}

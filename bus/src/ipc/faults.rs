//! Fault injection, for the tests and the spray tools only (the cargo feature `faults`): a
//! process of the same user can do all of this to a run, so the run's boundary is tried with
//! it — genuine frames kept as they came and replayed, frames of any content, frames longer
//! than a service's slice. No product binary turns the feature on.

use super::{send_on, AllocationStrategy, IpcTransport, Latest};
use crate::topic::{Reader, Topic};
use crate::transport::BusError;

impl IpcTransport {
    /// Like [`IpcTransport::watch`] on services of any kind (no history asked for), keeping
    /// each frame as it came, tag and all (the fault tests' replays of genuine frames).
    pub fn watch_wire(&mut self, topics: &[Topic]) -> Latest {
        self.latest_of(topics, 0, true)
    }

    /// Publish `wire` on `t` as it is, without a tag of this process (a fault test replaying
    /// a genuine frame); returns the number of subscribers reached.
    pub fn send_wire(&mut self, t: Topic, wire: &[u8]) -> Result<usize, BusError> {
        self.open_publisher(t)?;
        send_on(&self.pubs[&t], t, wire, true, &mut self.bells)
    }

    /// Publish a frame of `len` bytes of nothing on `t` through a publisher of its own whose
    /// slice is that long, as any process of the same user can open one (fault tests: a flood
    /// of long frames on a service of fixed-size frames); returns the subscribers reached.
    pub fn send_long(&mut self, t: Topic, len: usize) -> Result<usize, BusError> {
        if !self.long.contains_key(&t) {
            let s = self.sender_with(t, len, AllocationStrategy::Static)?;
            self.long.insert(t, s);
        }
        self.wire.clear();
        self.wire.resize(len, 0xa5);
        send_on(&self.long[&t], t, &self.wire, true, &mut self.bells)
    }

    /// Publish bytes of any content on `t`, tagged with this process's key (fault-injection
    /// tools: with a key of their own, every frame they send fails its tag); returns the
    /// number of subscribers reached.
    pub fn send_raw(&mut self, t: Topic, frame: &[u8]) -> Result<usize, BusError> {
        self.send(t, frame)
    }

    /// Clear every slot rung or marked on `reader`'s doorbell, as a same-user stranger can
    /// (the tests of a quiet frame whose mark is lost); false if the door is not there.
    pub fn clear_door(&self, reader: Reader) -> bool {
        super::door::clear(&self.prefix, reader, self.agents)
    }
}
